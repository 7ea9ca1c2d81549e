// The front end on real 64-beam scans. Figures printed here are the measured
// ones quoted in docs/frontend.md; thresholds sit just below them.
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <unordered_map>

#include "core/io/kitti.hpp"
#include "core/io/pcd.hpp"
#include "core/pipeline/front_end.hpp"
#include "test_support.hpp"

namespace segmap {
namespace {

const std::string kMulls = "data/mulls_demo_16scans/demo_data/pcd";
const std::string kObject = "data/kitti_object_6frames/training";

std::string scan_name(int i, const char* ext) {
  char b[32];
  std::snprintf(b, sizeof b, "/%06d%s", i, ext);
  return b;
}

// True when the points form one component under the growing radius.
bool connected(const std::vector<Eigen::Vector3f>& pts, float r) {
  std::unordered_map<uint64_t, std::vector<int>> cells;
  auto key = [&](const Eigen::Vector3i& c) {
    return (uint64_t(uint32_t(c.x() + (1 << 20))) << 42) | (uint64_t(uint32_t(c.y() + (1 << 20))) << 21) |
           uint64_t(uint32_t(c.z() + (1 << 20)));
  };
  auto cell = [&](const Eigen::Vector3f& p) { return Eigen::Vector3i((p / r).array().floor().cast<int>()); };
  for (int i = 0; i < static_cast<int>(pts.size()); ++i) cells[key(cell(pts[i]))].push_back(i);
  std::vector<char> seen(pts.size(), 0);
  std::vector<int> stack{0};
  seen[0] = 1;
  size_t reached = 1;
  while (!stack.empty()) {
    const int q = stack.back();
    stack.pop_back();
    const Eigen::Vector3i c = cell(pts[q]);
    for (int dx = -1; dx <= 1; ++dx)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dz = -1; dz <= 1; ++dz) {
          auto it = cells.find(key(c + Eigen::Vector3i(dx, dy, dz)));
          if (it == cells.end()) continue;
          for (int j : it->second)
            if (!seen[j] && (pts[j] - pts[q]).norm() <= r) { seen[j] = 1; ++reached; stack.push_back(j); }
        }
  }
  return reached == pts.size();
}

struct SegmentSummary {
  SegmentId id;
  Eigen::Vector3f centroid;
  size_t points;
};

std::vector<SegmentSummary> live_segments(const FrontEnd& fe) {
  std::vector<SegmentSummary> out;
  for (SegmentId id : fe.segmenter().segment_ids()) {
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    const auto& vox = fe.segmenter().voxels_of(id);
    for (Slot s : vox) sum += fe.local_map().centroid(s).cast<double>();
    out.push_back({id, (sum / vox.size()).cast<float>(), vox.size()});
  }
  return out;
}

TEST(RealScans, GroundIsGoneAndSegmentsAreCoherent) {
  SEGMAP_REQUIRE_SHARED(kMulls);
  FrontEndParams p;  // reference KITTI values, identity poses
  FrontEnd fe(p);
  size_t total_segments = 0;
  for (int i = 0; i < 16; ++i) {
    auto scan = io::read_pcd(test::shared_path(kMulls) + scan_name(i, ".pcd"));
    ASSERT_TRUE(scan.ok()) << scan.error();
    fe.process(*scan, StampedPose{0.1 * i, Eigen::Isometry3d::Identity()});
  }
  for (Slot s : fe.local_map().active_slots()) ASSERT_GE(fe.local_map().centroid(s).z(), -1.0f);
  for (const auto& seg : live_segments(fe)) {
    std::vector<Eigen::Vector3f> pts;
    for (Slot s : fe.segmenter().voxels_of(seg.id)) pts.push_back(fe.local_map().centroid(s));
    // Linked at 0.2 m when they grew; centroids drift inside their voxels as
    // points accumulate, so a link may stretch by up to two half-diagonals.
    for (float r : {0.2f, 0.25f, 0.3f, 0.37f})
      if (connected(pts, r)) { std::cout << "[measured] segment " << seg.id << " (" << pts.size() << " voxels) connected at " << r << " m\n"; break; }
    EXPECT_TRUE(connected(pts, 0.2f + 0.1f * std::sqrt(3.f))) << "segment " << seg.id;
    EXPECT_GE(pts.size(), 100u);
    EXPECT_LE(pts.size(), 15000u);
    ++total_segments;
  }
  std::cout << "[measured] accumulated 16 scans: " << total_segments << " live segments, "
            << fe.local_map().num_active() << " voxels\n";
  EXPECT_GE(total_segments, 5u);  // measured 9

  // Without ground removal the road joins everything into clusters beyond the
  // maximum size: the road is what the filter takes away.
  p.filter.remove_ground = false;
  FrontEnd with_ground(p);
  size_t below = 0;
  for (int i = 0; i < 4; ++i) {
    auto scan = io::read_pcd(test::shared_path(kMulls) + scan_name(i, ".pcd"));
    with_ground.process(*scan, StampedPose{0.1 * i, Eigen::Isometry3d::Identity()});
  }
  for (Slot s : with_ground.local_map().active_slots()) below += with_ground.local_map().centroid(s).z() < -1.5f;
  std::cout << "[measured] without ground removal: " << below << " voxels below -1.5 m\n";
  EXPECT_GT(below, 1000u);
}

TEST(RealScans, SameObjectsAreFoundInConsecutiveScans) {
  SEGMAP_REQUIRE_SHARED(kMulls);
  // Each scan segmented on its own (no decimation: one scan is sparse), then
  // segments matched to the next scan's by centroid distance (motion ~0.25 m/scan).
  FrontEndParams p;
  p.filter.decimate = false;
  std::vector<std::vector<SegmentSummary>> per_scan;
  for (int i = 0; i < 16; ++i) {
    FrontEnd fe(p);
    auto scan = io::read_pcd(test::shared_path(kMulls) + scan_name(i, ".pcd"));
    ASSERT_TRUE(scan.ok()) << scan.error();
    fe.process(*scan, StampedPose{});
    per_scan.push_back(live_segments(fe));
  }
  size_t big = 0, matched = 0;
  for (int i = 0; i + 1 < 16; ++i) {
    for (const auto& s : per_scan[i]) {
      if (s.points < 200) continue;
      ++big;
      float best = INFINITY;
      for (const auto& t : per_scan[i + 1]) best = std::min(best, (t.centroid - s.centroid).norm());
      matched += best < 1.0f;
    }
  }
  const double ratio = static_cast<double>(matched) / big;
  std::cout << "[measured] consecutive-scan correspondence: " << matched << " / " << big << " = " << ratio << "\n";
  EXPECT_GE(big, 100u);
  EXPECT_GE(ratio, 0.70);  // measured 178 / 239 = 0.74
}

TEST(RealScans, PersistentIdsInTheAccumulatedMap) {
  SEGMAP_REQUIRE_SHARED(kMulls);
  FrontEndParams p;
  FrontEnd fe(p);
  std::set<SegmentId> prev;
  size_t kept = 0, total = 0;
  for (int i = 0; i < 16; ++i) {
    auto scan = io::read_pcd(test::shared_path(kMulls) + scan_name(i, ".pcd"));
    const auto& r = fe.process(*scan, StampedPose{0.1 * i, Eigen::Isometry3d::Identity()});
    std::map<SegmentId, SegmentId> renamed;
    for (const auto& m : r.events.merges) renamed[m.before] = m.after;
    const auto now = fe.segmenter().segment_ids();
    const std::set<SegmentId> alive(now.begin(), now.end());
    std::set<SegmentId> retired(r.events.retired.begin(), r.events.retired.end());
    for (SegmentId id : prev) {
      ++total;
      const SegmentId follow = renamed.count(id) ? renamed[id] : id;
      kept += alive.count(follow) > 0 || retired.count(id) > 0;
    }
    prev = alive;
  }
  std::cout << "[measured] ids followed from scan to scan: " << kept << " / " << total << "\n";
  EXPECT_GT(total, 100u);  // 16 scans of a street hold many segments to follow
  EXPECT_EQ(kept, total) << "a segment vanished without a merge or retirement event";
}

// KITTI object labels: 3D boxes in the rectified camera frame (SOURCE.md).
struct Box {
  std::string type;
  double h, w, l, x, y, z, ry;
};

std::vector<Box> read_boxes(const std::string& path) {
  std::vector<Box> boxes;
  std::ifstream in(path);
  std::string line;
  while (std::getline(in, line)) {
    std::istringstream s(line);
    Box b;
    double skip;
    s >> b.type;
    for (int k = 0; k < 7; ++k) s >> skip;
    s >> b.h >> b.w >> b.l >> b.x >> b.y >> b.z >> b.ry;
    if (b.type != "DontCare") boxes.push_back(b);
  }
  return boxes;
}

TEST(RealScans, EachWellObservedCarIsOneSegment) {
  SEGMAP_REQUIRE_SHARED(kObject);
  FrontEndParams p;
  p.filter.decimate = false;  // a single scan: keep every point
  int boxes_checked = 0;
  for (int f = 0; f < 6; ++f) {
    const std::string root = test::shared_path(kObject);
    auto scan = io::read_kitti_bin(root + "/velodyne" + scan_name(f, ".bin"));
    ASSERT_TRUE(scan.ok()) << scan.error();
    auto calib = io::read_kitti_calib(root + "/calib" + scan_name(f, ".txt"));
    ASSERT_TRUE(calib.ok()) << calib.error();
    auto tr = io::calib_transform(*calib, "Tr_velo_to_cam", "calib");
    ASSERT_TRUE(tr.ok());
    Eigen::Matrix3d R0;
    for (int k = 0; k < 9; ++k) R0(k / 3, k % 3) = calib->at("R0_rect")[k];
    FrontEnd fe(p);
    fe.process(*scan, StampedPose{});
    for (const Box& b : read_boxes(root + "/label_2" + scan_name(f, ".txt"))) {
      if (b.type != "Car") continue;
      auto inside = [&](const Eigen::Vector3f& pv) {
        const Eigen::Vector3d q = R0 * (*tr * pv.cast<double>());
        const double u = std::cos(b.ry) * (q.x() - b.x) - std::sin(b.ry) * (q.z() - b.z);
        const double v = std::sin(b.ry) * (q.x() - b.x) + std::cos(b.ry) * (q.z() - b.z);
        return std::abs(u) <= b.l / 2 && std::abs(v) <= b.w / 2 && q.y() - b.y <= 0 && q.y() - b.y >= -b.h;
      };
      size_t raw = 0;
      for (size_t i = 0; i < scan->size(); ++i) raw += inside(scan->point(i));
      std::map<SegmentId, size_t> by_segment;
      size_t box_voxels = 0;
      for (Slot s : fe.local_map().active_slots()) {
        if (!inside(fe.local_map().centroid(s))) continue;
        ++box_voxels;
        ++by_segment[fe.segmenter().segment_of(s)];
      }
      SegmentId best = kNoId;
      size_t best_n = 0;
      for (auto [id, n] : by_segment)
        if (id >= 0 && n > best_n) { best = id; best_n = n; }
      const size_t seg_size = best >= 0 ? fe.segmenter().voxels_of(best).size() : 0;
      const double coverage = box_voxels ? double(best_n) / box_voxels : 0.0;
      const double purity = seg_size ? double(best_n) / seg_size : 0.0;
      std::cout << "[measured] frame " << f << " car at " << b.z << " m: " << raw << " points, " << box_voxels
                << " voxels above the ground cut, coverage " << coverage << ", purity " << purity << "\n";
      if (raw < 100) continue;
      ++boxes_checked;
      // Measured on frame 3 (the only car with >= 100 points): coverage 0.81, purity 0.99.
      EXPECT_GE(coverage, 0.75) << "frame " << f;
      EXPECT_GE(purity, 0.9) << "frame " << f;
    }
  }
  EXPECT_GE(boxes_checked, 1);
}

}  // namespace
}  // namespace segmap

namespace segmap {
namespace {

TEST(RealScans, NonFiniteReturnsNeverReachTheLocalMap) {
  SEGMAP_REQUIRE_SHARED("data/mulls_demo_16scans/demo_data/pcd/000000.pcd");
  auto scan = io::read_pcd(test::shared_path("data/mulls_demo_16scans/demo_data/pcd/000000.pcd"));
  ASSERT_TRUE(scan.ok()) << scan.error();
  FrontEndParams params;
  params.filter.decimate = false;  // the same returns on both sides, not the same indices
  FrontEnd clean(params), dirty(params);
  PointCloud damaged = *scan;
  for (size_t i = 0; i < damaged.size(); i += 7) (i % 2 ? damaged.x : damaged.z)[i] = i % 3 ? NAN : INFINITY;
  PointCloud kept = *scan;
  kept.clear();
  for (size_t i = 0; i < scan->size(); ++i)
    if (i % 7 != 0) kept.push_back(scan->x[i], scan->y[i], scan->z[i], scan->intensity[i]);
  const FrameResult& a = clean.process(kept, StampedPose{});
  const FrameResult& b = dirty.process(damaged, StampedPose{});
  ASSERT_GT(a.filtered_points, 10000u);  // the comparison is of a real scan's returns, not of two empty maps
  ASSERT_GT(clean.local_map().num_active(), 1000u);
  EXPECT_EQ(b.filtered_points, a.filtered_points);
  EXPECT_EQ(dirty.local_map().num_active(), clean.local_map().num_active());
  EXPECT_EQ(dirty.local_map().points_out_of_range(), 0u);
}

}  // namespace
}  // namespace segmap
