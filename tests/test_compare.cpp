// Scan and segment statistics for setting simulated scans beside real ones
// (tools/eval/compare.hpp): the Kolmogorov-Smirnov distance against a
// brute-force one, and the statistics of real and simulated scans.
#include <algorithm>
#include <cstdio>
#include <iostream>
#include <random>

#include "core/io/kitti.hpp"
#include "test_support.hpp"
#include "tools/eval/compare.hpp"
#include "tools/sim/lidar.hpp"
#include "tools/sim/route.hpp"

namespace segmap::eval {
namespace {

// The largest gap between the two empirical CDFs, evaluated at every value of either sample.
double brute_ks(const std::vector<double>& a, const std::vector<double>& b) {
  double d = 0;
  std::vector<double> at = a;
  at.insert(at.end(), b.begin(), b.end());
  for (double x : at) {
    const double fa = double(std::count_if(a.begin(), a.end(), [&](double v) { return v <= x; })) / double(a.size());
    const double fb = double(std::count_if(b.begin(), b.end(), [&](double v) { return v <= x; })) / double(b.size());
    d = std::max(d, std::abs(fa - fb));
  }
  return d;
}

TEST(Compare, KolmogorovSmirnovMatchesTheBruteForceOneOnRandomSamples) {
  std::mt19937 rng(3);
  for (int trial = 0; trial < 300; ++trial) {
    std::uniform_int_distribution<int> n(1, 40), value(0, 12);  // small integers: many ties
    std::normal_distribution<double> shift(0, 3);
    const double s = shift(rng);
    std::vector<double> a(n(rng)), b(n(rng));
    for (auto& x : a) x = value(rng);
    for (auto& x : b) x = value(rng) + std::round(s);
    EXPECT_NEAR(ks_distance(a, b), brute_ks(a, b), 1e-12);
    EXPECT_NEAR(ks_distance(a, b), ks_distance(b, a), 1e-12);
    EXPECT_EQ(ks_distance(a, a), 0.0);
  }
  EXPECT_EQ(ks_distance({1, 2, 3}, {4, 5}), 1.0);
  EXPECT_EQ(ks_distance({}, {4, 5}), 0.0);
}

TEST(Compare, HistogramsShareEdgesAndSumToOne) {
  ScanStatistics a, b;
  std::mt19937 rng(5);
  std::normal_distribution<double> g;
  for (int i = 0; i < 1000; ++i) {
    a.values["x"].push_back(g(rng));
    b.values["x"].push_back(2 + g(rng));
  }
  b.values["only_b"] = {1.0};
  const auto stats = compare_statistics(a, b, 20);
  ASSERT_EQ(stats.size(), 1u);  // a statistic of one set alone is not compared
  const auto& c = stats[0];
  EXPECT_EQ(c.edges.size(), 21u);
  double sa = 0, sb = 0;
  for (double h : c.hist_a) sa += h;
  for (double h : c.hist_b) sb += h;
  EXPECT_NEAR(sa, 1.0, 1e-9);
  EXPECT_NEAR(sb, 1.0, 1e-9);
  EXPECT_NEAR(c.median_a, 0.0, 0.15);
  EXPECT_NEAR(c.median_b, 2.0, 0.15);
  EXPECT_GT(c.ks, 0.6);  // two unit normals 2 apart: 2 * Phi(1) - 1 = 0.68
  EXPECT_LT(c.ks, 0.76);
}

ScanStatisticsParams full_density() {
  ScanStatisticsParams p;
  p.front_end.filter.decimate = false;
  return p;
}

// What the statistics read on real KITTI scans (../shared's SOURCE.md: one
// scan at full density gives about 26 segments; KITTI keeps ~120 k points of
// the HDL-64E's turn).
TEST(Compare, StatisticsOfRealScans) {
  SEGMAP_REQUIRE_SHARED("data/real_semantickitti/kitti00_000000-000005");
  const auto params = full_density();
  ScanStatistics real;
  for (const char* f : {"000000", "000003"}) {
    auto scan = io::read_kitti_bin(test::shared_path("data/real_semantickitti/kitti00_000000-000005/velodyne/") + f + ".bin");
    ASSERT_TRUE(scan.ok()) << scan.error();
    add_scan_statistics(*scan, params, &real);
  }
  const auto& v = real.values;
  ASSERT_EQ(v.at("scan.points").size(), 2u);
  for (double share : v.at("scan.returned_share")) {
    EXPECT_GT(share, 0.85);
    EXPECT_LT(share, 1.0);
  }
  for (double n : v.at("scan.segments")) {
    EXPECT_GE(n, 15);
    EXPECT_LE(n, 40);
  }
  for (double g : v.at("scan.ground_share")) {
    EXPECT_GT(g, 0.4);  // most returns of a street scan are road
    EXPECT_LT(g, 0.9);
  }
  const auto& seg = v.at("segment.voxels");
  EXPECT_EQ(seg.size(), v.at("segment.points").size());
  for (size_t i = 0; i < seg.size(); ++i) {
    EXPECT_GE(seg[i], 100);  // the segmenter's minimum cluster
    EXPECT_GE(v.at("segment.points")[i], seg[i]);  // every voxel holds a point
    EXPECT_GT(v.at("segment.grid_occupancy")[i], 0.0);
    EXPECT_LT(v.at("segment.grid_occupancy")[i], 0.3);
  }
  // The elevations span the HDL-64E's beams (+2 to -24.8 degrees), give or take the mounting.
  const auto& el = v.at("point.elevation_deg");
  EXPECT_GT(*std::min_element(el.begin(), el.end()), -28.0);
  EXPECT_LT(*std::max_element(el.begin(), el.end()), 5.0);
  // Comparing a set with itself reads no difference anywhere.
  for (const auto& c : compare_statistics(real, real)) EXPECT_EQ(c.ks, 0.0) << c.name;
}

double mean_ks(const std::vector<StatisticComparison>& stats) {
  double sum = 0;
  for (const auto& c : stats) sum += c.ks;
  return stats.empty() ? 1.0 : sum / double(stats.size());
}

const StatisticComparison& statistic(const std::vector<StatisticComparison>& stats, const std::string& name) {
  for (const auto& c : stats)
    if (c.name == name) return c;
  ADD_FAILURE() << "no statistic " << name;
  return stats.front();
}

// The street-detail world set beside the real KITTI 00 scans of the same
// places (frames 0-5, as scripts/compare-sim-real) is nearer to them than the
// basic world, overall and in what it was made to change: more segments a
// scan, segments that scatter about their planes, less of a scan on open ground.
TEST(Compare, StreetDetailIsNearerToRealScansThanTheBasicWorld) {
  SEGMAP_REQUIRE_SHARED("data/real_semantickitti/kitti00_000000-000005");
  SEGMAP_REQUIRE_SHARED("data/kitti00_gt_poses/KITTI_00_gt.txt");
  const auto params = full_density();
  ScanStatistics real;
  for (int f = 0; f < 6; ++f) {
    char name[32];
    std::snprintf(name, sizeof name, "%06d.bin", f);
    auto scan = io::read_kitti_bin(test::shared_path("data/real_semantickitti/kitti00_000000-000005/velodyne/") + name);
    ASSERT_TRUE(scan.ok()) << scan.error();
    add_scan_statistics(*scan, params, &real);
  }
  auto route = sim::load_route(test::shared_path("data/kitti00_gt_poses/KITTI_00_gt.txt"));
  ASSERT_TRUE(route.ok()) << route.error();
  const sim::LidarParams lidar;
  *route = sim::resample_route(*route, lidar.rate_hz);
  std::vector<StatisticComparison> by_detail[2];
  for (const auto detail : {sim::WorldDetail::kBasic, sim::WorldDetail::kStreet}) {
    sim::WorldParams wp;
    wp.seed = 101;
    wp.detail = detail;
    auto world = sim::generate_world(*route, wp);
    ASSERT_TRUE(world.ok()) << world.error();
    const sim::Scene scene(*world);
    ScanStatistics simulated;
    for (size_t f = 0; f < 6; ++f) {
      PointCloud scan;
      sim::render_scan(scene, lidar, sim::sensor_pose(*world, route->samples[f], lidar.mount_height_m),
                       route->samples[f].time, f, &scan);
      add_scan_statistics(scan, params, &simulated);
    }
    by_detail[static_cast<int>(detail)] = compare_statistics(real, simulated);
  }
  const auto &basic = by_detail[0], &street = by_detail[1];
  std::cout << "[measured] sim vs real KITTI 00 frames 0-5, mean KS: basic " << mean_ks(basic) << ", street "
            << mean_ks(street) << "\n";
  EXPECT_LT(mean_ks(street), mean_ks(basic) - 0.03);
  auto nearer = [&](const std::string& name) {
    const auto &b = statistic(basic, name), &s = statistic(street, name);
    EXPECT_LT(std::abs(s.median_b - s.median_a), std::abs(b.median_b - b.median_a))
        << name << ": real " << s.median_a << ", basic " << b.median_b << ", street " << s.median_b;
  };
  for (const char* name : {"scan.segments", "scan.ground_share", "segment.eigen.scattering",
                           "segment.eigen.planarity", "segment.extent_major_m", "segment.extent_minor_m"})
    nearer(name);
}

}  // namespace
}  // namespace segmap::eval
