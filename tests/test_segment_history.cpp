// Segments' views over time (core/description/segment_history) on a
// simulated drive: the per-scan view budget (description.max_views_per_scan).
#include <set>

#include "core/io/kitti.hpp"
#include "core/pipeline/front_end.hpp"
#include "sim_dataset.hpp"
#include "test_support.hpp"
#include "tools/sim/simulate.hpp"

namespace segmap {
namespace {

struct Drive {
  size_t views = 0, redescriptions = 0, most_in_a_scan = 0;
};

// Drives the front end along `dir`'s scans, then holds still on the last one
// until nothing waits; checks the budget's promises on every scan.
Drive drive(const std::string& dir, int budget) {
  auto seq = io::open_kitti_sequence(dir);
  EXPECT_TRUE(seq.ok()) << seq.error();
  if (!seq.ok()) return {};
  FrontEndParams p;
  p.description.max_views_per_scan = budget;
  FrontEnd fe(p);
  Drive d;
  auto step = [&](const PointCloud& scan, const StampedPose& pose, const std::string& what) {
    const FrameResult& r = fe.process(scan, pose);
    d.views += r.described.size();
    d.most_in_a_scan = std::max(d.most_in_a_scan, r.described.size());
    if (budget > 0) {
      EXPECT_LE(r.described.size(), static_cast<size_t>(budget)) << what;
    }
    bool redescribed = false;
    for (const auto& v : r.described) redescribed |= v.view_index > 0;
    d.redescriptions += redescribed;
    // New segments first: a grown one's next view never goes before a live
    // segment that has none.
    if (redescribed)
      for (SegmentId id : fe.segmenter().segment_ids())
        if (!fe.history().find(id))
          ADD_FAILURE() << what << ": segment " << id << " waits for its first view behind a re-description";
  };
  std::unique_ptr<PointCloud> last;
  StampedPose last_pose;
  for (size_t i = 0; i < seq->scan_files.size(); ++i) {
    auto scan = io::read_kitti_bin(seq->scan_files[i]);
    EXPECT_TRUE(scan.ok()) << scan.error();
    if (!scan.ok()) return d;
    last_pose = {0.1 * static_cast<double>(i), seq->poses[i]};
    step(*scan, last_pose, "scan " + std::to_string(i));
    last = std::make_unique<PointCloud>(std::move(*scan));
  }
  // Standing still: no segment grows, so what waits drains at the budget's pace.
  for (int k = 0; k < 200 && fe.history().waiting() > 0; ++k) {
    last_pose.time += 0.1;
    step(*last, last_pose, "standing still, scan " + std::to_string(k));
  }
  EXPECT_EQ(fe.history().waiting(), 0u);
  // Caught up: every live segment has a view.
  for (SegmentId id : fe.segmenter().segment_ids()) {
    const Segment* seg = fe.history().find(id);
    EXPECT_TRUE(seg && !seg->views.empty()) << "live segment " << id << " never described";
  }
  return d;
}

TEST(SegmentHistory, ViewBudgetDescribesNewSegmentsFirstAndCatchesUp) {
  sim::WorldParams wp;
  wp.seed = 21;
  const sim::Route route = sim::loop_route(120);
  auto world = sim::generate_world(route, wp);
  ASSERT_TRUE(world.ok()) << world.error();
  const auto dirs = test::render_robots(*world, 0, 60, 1, "history_budget");
  ASSERT_EQ(dirs.size(), 1u);
  const Drive all = drive(dirs[0], 0);
  std::printf("[measured] no budget: %zu views, at most %zu in a scan\n", all.views, all.most_in_a_scan);
  ASSERT_GT(all.most_in_a_scan, 4u);  // the budgets below bind
  for (int budget : {1, 4}) {
    const Drive d = drive(dirs[0], budget);
    std::printf("[measured] budget %d: %zu views, %zu scans re-described\n", budget, d.views, d.redescriptions);
    // Waiting segments are described from their voxels when their turn comes,
    // so growth that happened while they waited needs no view of its own.
    EXPECT_LE(d.views, all.views + 5) << "budget " << budget;
    EXPECT_GT(d.views, 0u);
  }
}

// A service's history (keep_complete_segments off) forgets what is complete:
// it describes exactly what the full history describes, scan by scan, while
// holding only the segments of the local map (what made segmapd's memory grow
// with every scan it had ever seen before).
TEST(SegmentHistory, ForgettingCompleteSegmentsChangesNoViewAndBoundsTheHistory) {
  sim::WorldParams wp;
  wp.seed = 23;
  const sim::Route route = sim::loop_route(240);
  auto world = sim::generate_world(route, wp);
  ASSERT_TRUE(world.ok()) << world.error();
  const auto dirs = test::render_robots(*world, 0, 150, 1, "history_forget");
  auto seq = io::open_kitti_sequence(dirs[0]);
  ASSERT_TRUE(seq.ok()) << seq.error();
  FrontEndParams keep, forget;
  forget.description.keep_complete_segments = false;
  FrontEnd full(keep), service(forget);
  size_t most_kept = 0, most_forgetting = 0, views = 0;
  for (size_t i = 0; i < seq->scan_files.size(); ++i) {
    auto scan = io::read_kitti_bin(seq->scan_files[i]);
    ASSERT_TRUE(scan.ok()) << scan.error();
    const StampedPose pose{0.1 * static_cast<double>(i), seq->poses[i]};
    const FrameResult& a = full.process(*scan, pose);
    const FrameResult& b = service.process(*scan, pose);
    ASSERT_EQ(a.described.size(), b.described.size()) << "scan " << i;
    for (size_t k = 0; k < a.described.size(); ++k) {
      ASSERT_EQ(a.described[k].id, b.described[k].id) << "scan " << i;
      ASSERT_EQ(a.described[k].view_index, b.described[k].view_index) << "scan " << i;
      const SegmentView& va = full.history().find(a.described[k].id)->views[a.described[k].view_index];
      const SegmentView& vb = service.history().find(b.described[k].id)->views[b.described[k].view_index];
      ASSERT_EQ(va.points, vb.points) << "scan " << i;
      ASSERT_EQ(va.eigen, vb.eigen) << "scan " << i;
    }
    views += a.described.size();
    // Forgotten: nothing complete outlives the scan after it completed.
    size_t complete = 0;
    for (const auto& [id, seg] : service.history().segments()) complete += seg.complete;
    ASSERT_LE(complete, a.events.retired.size() + a.events.merges.size()) << "scan " << i;
    most_kept = std::max(most_kept, full.history().segments().size());
    most_forgetting = std::max(most_forgetting, service.history().segments().size());
  }
  std::printf("[measured] %zu views; segments in the history at most: all kept %zu, complete ones forgotten %zu\n",
              views, most_kept, most_forgetting);
  ASSERT_GT(views, 50u);
  EXPECT_LT(most_forgetting * 2, most_kept) << "a lap and a quarter retires most of what it saw";
  EXPECT_TRUE(service.history().merge_events().empty());
}

}  // namespace
}  // namespace segmap
