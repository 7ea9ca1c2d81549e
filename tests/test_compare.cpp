// Scan and segment statistics for setting simulated scans beside real ones
// (tools/eval/compare.hpp): the Kolmogorov-Smirnov distance against a
// brute-force one, and the statistics of real and simulated scans.
#include <algorithm>
#include <random>

#include "core/io/kitti.hpp"
#include "test_support.hpp"
#include "tools/eval/compare.hpp"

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

}  // namespace
}  // namespace segmap::eval
