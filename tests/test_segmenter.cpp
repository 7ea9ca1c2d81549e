// The incremental segmenter: the reference's four cases (§14.7) with their
// inputs and expectations, then properties on random worlds.
#include <map>
#include <numeric>
#include <random>
#include <set>

#include "core/segmentation/incremental_segmenter.hpp"
#include "test_support.hpp"

namespace segmap {
namespace {

using test::PointSet;

SegmenterParams reference_params() {
  SegmenterParams p;
  p.radius_for_growing_m = 2.0;
  p.max_cluster_size = 1000;
  p.min_cluster_size = 2;
  return p;
}

struct Case {
  std::vector<std::array<float, 4>> points;  // x y z prior-cluster
  std::vector<SegmentId> prior_table;
  SegmentId next_id = 1;
  std::vector<uint32_t> expected_clusters;
  std::vector<SegmentId> expected_table;
  std::vector<size_t> expected_sizes;
  std::vector<SegmentMerge> expected_merges;
};

// Cluster ids are internal; the outcome is the partition they describe, the
// segment of every point, the segment sizes and the renames.
void check(const Case& c) {
  PointSet cloud;
  std::vector<uint32_t> prior;
  std::vector<Slot> seeds;
  for (const auto& p : c.points) {
    cloud.points.emplace_back(p[0], p[1], p[2]);
    prior.push_back(static_cast<uint32_t>(p[3]));
    if (p[3] == 0) seeds.push_back(static_cast<Slot>(cloud.points.size() - 1));
  }
  IncrementalSegmenter seg(reference_params());
  seg.restore(prior, c.prior_table, c.next_id);
  SegmentationEvents ev;
  seg.grow(cloud, seeds, nullptr, &ev);

  const size_t n = c.points.size();
  for (size_t i = 0; i < n; ++i) {
    EXPECT_NE(seg.cluster_of(i), 0u) << "point " << i << " has no cluster";
    for (size_t j = 0; j < n; ++j)
      EXPECT_EQ(seg.cluster_of(i) == seg.cluster_of(j), c.expected_clusters[i] == c.expected_clusters[j])
          << "points " << i << " and " << j;
    EXPECT_EQ(seg.segment_of(i), c.expected_table[c.expected_clusters[i]]) << "point " << i;
  }
  size_t valid = 0;
  for (size_t k = 0; k < c.expected_table.size(); ++k) {
    if (c.expected_table[k] <= 0) continue;
    ++valid;
    EXPECT_EQ(seg.voxels_of(c.expected_table[k]).size(), c.expected_sizes[k]) << "segment " << c.expected_table[k];
  }
  EXPECT_EQ(seg.num_segments(), valid);
  ASSERT_EQ(ev.merges.size(), c.expected_merges.size());
  for (size_t k = 0; k < ev.merges.size(); ++k) {
    EXPECT_EQ(ev.merges[k].before, c.expected_merges[k].before);
    EXPECT_EQ(ev.merges[k].after, c.expected_merges[k].after);
  }
}

TEST(ReferenceSegmenterCases, SingleCluster) {
  check({{{0, 0, 0, 0}, {-1.99f, 0, 0, 0}, {1, 0.4f, -0.7f, 0}, {0.3f, 0.7f, 0.2f, 0}, {0.6f, -0.2f, 0.4f, 0}},
         {}, 1, {1, 1, 1, 1, 1}, {kNoId, 1}, {0, 5}, {}});
}

TEST(ReferenceSegmenterCases, MultipleClusters) {
  check({{{0, 0, 0, 0}, {10.4f, 9.4f, 9.2f, 0}, {0.4f, 0.4f, -0.2f, 0}, {-50.4f, 0.4f, 0.2f, 0},
          {-0.3f, -0.8f, 0.3f, 0}, {10.2f, 10.3f, 9.3f, 0}},
         {}, 1, {1, 2, 1, 3, 1, 2}, {kNoId, 1, 2, kNoId}, {0, 3, 2, 0}, {}});
}

TEST(ReferenceSegmenterCases, IncrementalClustering) {
  check({{{-5.0f, 2.0f, -4.2f, 6}, {-73.0f, 3.0f, 0.2f, 2}, {1.4f, 16.3f, -4.2f, 0}, {1.8f, -2.3f, 34.8f, 0},
          {-4.8f, 2.5f, -3.6f, 6}, {-5.4f, 4.2f, -4.4f, 0}, {-5.4f, 2.3f, -4.4f, 6}, {2.0f, 15.0f, -3.4f, 3}},
         {kNoId, kNoId, kNoId, kNoId, kNoId, kNoId, 1}, 2,
         {3, 1, 2, 4, 3, 3, 3, 2}, {kNoId, kNoId, 2, 1, kNoId}, {0, 0, 2, 4, 0}, {}});
}

TEST(ReferenceSegmenterCases, JoinClusters) {
  check({{{0, 0, 0, 1}, {1.8f, -2.3f, 34.8f, 2}, {1.5f, 0.2f, -0.1f, 0}, {3.2f, 0.5f, -0.8f, 3},
          {-0.4f, -0.3f, -1.2f, 1}, {3.0f, 0, 0, 3}},
         {kNoId, 1, kNoId, 2}, 3, {1, 2, 1, 1, 1, 1}, {kNoId, 1, kNoId}, {0, 5, 0}, {{2, 1}}});
}

// ---- Properties on random worlds ----

// Connected components of the radius graph over the active voxels.
std::vector<std::vector<Slot>> components(const DynamicVoxelGrid& grid, float r) {
  std::map<Slot, int> comp;
  std::vector<std::vector<Slot>> out;
  for (Slot s : grid.active_slots()) {
    if (comp.count(s)) continue;
    out.emplace_back();
    std::vector<Slot> stack{s};
    comp[s] = static_cast<int>(out.size()) - 1;
    while (!stack.empty()) {
      const Slot q = stack.back();
      stack.pop_back();
      out.back().push_back(q);
      // The grid's radius search is itself checked against brute force (test_voxel_grid).
      grid.for_each_neighbor(grid.centroid(q), r, [&](Slot a) {
        if (comp.count(a)) return;
        comp[a] = comp[s];
        stack.push_back(a);
      });
    }
  }
  return out;
}

// Random objects (blobs, walls, poles) revealed in random batches of points.
PointCloud random_world(std::mt19937& rng, int objects) {
  PointCloud pts;
  std::uniform_real_distribution<float> u(0.f, 1.f);
  for (int o = 0; o < objects; ++o) {
    const Eigen::Vector3f c(u(rng) * 16 - 8, u(rng) * 16 - 8, u(rng) * 2);
    const Eigen::Vector3f ext(0.2f + 2 * u(rng), 0.2f + 2 * u(rng), 0.2f + 2 * u(rng));
    const int n = 50 + static_cast<int>(u(rng) * 1500);
    for (int i = 0; i < n; ++i) {
      const Eigen::Vector3f p = c + Eigen::Vector3f(u(rng) - 0.5f, u(rng) - 0.5f, u(rng) - 0.5f).cwiseProduct(ext);
      pts.push_back(p.x(), p.y(), p.z());
    }
  }
  std::vector<size_t> order(pts.size());
  std::iota(order.begin(), order.end(), 0);
  std::shuffle(order.begin(), order.end(), rng);
  // Snapped to voxel centres, one point per voxel: centroids never drift, so
  // adjacency can only appear through new voxels (as the reference, we do not
  // re-grow old voxels whose centroids moved).
  PointCloud shuffled;
  std::set<std::array<int, 3>> seen;
  for (size_t i : order) {
    const std::array<int, 3> c = {int(std::floor(pts.x[i] * 10)), int(std::floor(pts.y[i] * 10)), int(std::floor(pts.z[i] * 10))};
    if (!seen.insert(c).second) continue;
    shuffled.push_back(0.1f * c[0] + 0.05f, 0.1f * c[1] + 0.05f, 0.1f * c[2] + 0.05f);
  }
  return shuffled;
}

TEST(SegmenterProperties, IncrementalEqualsBatchClustering) {
  for (int seed = 0; seed < 12; ++seed) {
    std::mt19937 rng(seed);
    const PointCloud world = random_world(rng, 12);
    SegmenterParams p;
    p.min_cluster_size = 20;
    p.max_cluster_size = 1000000;
    p.radius_for_growing_m = 0.21;  // no voxel-centre distance lies near it: no float ties
    DynamicVoxelGrid grid(0.1, 1);
    IncrementalSegmenter seg(p);
    SegmentationEvents ev;
    std::vector<Slot> created;
    std::map<SegmentId, SegmentId> alias;  // merged id -> surviving id
    const size_t batches = 3 + seed % 8;
    for (size_t b = 0; b < batches; ++b) {
      PointCloud part;
      for (size_t i = b; i < world.size(); i += batches) part.push_back(world.x[i], world.y[i], world.z[i]);
      grid.insert(part, &created);
      ev.clear();
      seg.grow(grid, created, nullptr, &ev);
      for (const auto& m : ev.merges) {
        EXPECT_LT(m.after, m.before) << "the older id must survive a merge";
        alias[m.before] = m.after;
      }
      EXPECT_TRUE(ev.retired.empty());
    }
    const auto comps = components(grid, 0.21f);
    size_t expected_segments = 0;
    for (const auto& comp : comps) {
      const SegmentId id = seg.segment_of(comp.front());
      for (Slot s : comp) ASSERT_EQ(seg.segment_of(s), id) << "a component was split (seed " << seed << ")";
      if (comp.size() >= 20) {
        ++expected_segments;
        ASSERT_GE(id, 1);
        ASSERT_EQ(seg.voxels_of(id).size(), comp.size());
      } else {
        ASSERT_EQ(id, kNoId);
      }
    }
    ASSERT_EQ(seg.num_segments(), expected_segments) << "segments spanning two components (seed " << seed << ")";
  }
}

TEST(SegmenterProperties, SegmentsRetireWhenTheyLeaveTheLocalMap) {
  std::mt19937 rng(3);
  const PointCloud world = random_world(rng, 10);
  SegmenterParams p;
  p.min_cluster_size = 20;
  DynamicVoxelGrid grid(0.1, 1);
  IncrementalSegmenter seg(p);
  SegmentationEvents ev;
  std::vector<Slot> created, removed;
  grid.insert(world, &created);
  seg.grow(grid, created, nullptr, &ev);
  const auto before = seg.segment_ids();
  ASSERT_GE(before.size(), 3u);
  // Keep a 6 m cylinder around (0, 0): whatever crosses its boundary retires.
  std::set<SegmentId> crossing, inside;
  for (SegmentId id : before) {
    bool out = false;
    for (Slot s : seg.voxels_of(id)) out |= grid.centroid(s).head<2>().norm() > 6.f;
    (out ? crossing : inside).insert(id);
  }
  grid.evict(Eigen::Vector3d::Zero(), 6.0, -100, 100, &removed);
  ev.clear();
  seg.remove(removed, &ev);
  EXPECT_EQ(std::set<SegmentId>(ev.retired.begin(), ev.retired.end()), crossing);
  const auto after = seg.segment_ids();
  EXPECT_EQ(std::set<SegmentId>(after.begin(), after.end()), inside);
  // New points touching a retired remnant never revive it.
  grid.insert(world, &created);
  ev.clear();
  seg.grow(grid, created, nullptr, &ev);
  for (SegmentId id : ev.grown) EXPECT_FALSE(crossing.count(id));
}

TEST(SegmenterProperties, ClustersAboveMaxSizeAreInvalidForGood) {
  PointSet cloud;
  for (int i = 0; i < 50; ++i) cloud.points.emplace_back(0.1f * i, 0, 0);
  SegmenterParams p;
  p.min_cluster_size = 5;
  p.max_cluster_size = 30;
  IncrementalSegmenter seg(p);
  SegmentationEvents ev;
  std::vector<Slot> first(20);
  std::iota(first.begin(), first.end(), 0);
  PointSet part{{cloud.points.begin(), cloud.points.begin() + 20}};
  seg.grow(part, first, nullptr, &ev);
  ASSERT_EQ(ev.grown.size(), 1u);
  const SegmentId id = ev.grown[0];
  std::vector<Slot> rest(30);
  std::iota(rest.begin(), rest.end(), 20);
  ev.clear();
  seg.grow(cloud, rest, nullptr, &ev);
  EXPECT_TRUE(ev.grown.empty());
  EXPECT_EQ(ev.retired, std::vector<SegmentId>({id}));
  EXPECT_EQ(seg.segment_of(0), kInvId);
}

TEST(SegmenterProperties, SmoothnessPolicySplitsPlanesAtACorner) {
  // Two perpendicular walls meeting at x = 0: Euclidean growing joins them,
  // the smoothness policy keeps them apart.
  DynamicVoxelGrid grid(0.1, 1);
  PointCloud pts;
  for (int i = 0; i < 30; ++i)
    for (int k = 0; k < 20; ++k) {
      pts.push_back(0.1f * i + 0.05f, 0.05f, 0.1f * k + 0.05f);  // wall y = 0.05, x > 0
      pts.push_back(0.05f, 0.1f * i + 0.15f, 0.1f * k + 0.05f);  // wall x = 0.05, y > 0.1
    }
  std::vector<Slot> created;
  grid.insert(pts, &created);
  SegmenterParams p;
  p.min_cluster_size = 50;
  IncrementalSegmenter euclid(p);
  SegmentationEvents ev;
  euclid.grow(grid, created, nullptr, &ev);
  EXPECT_EQ(euclid.num_segments(), 1u);

  p.policy = SegmenterParams::Policy::kSmoothness;
  p.normal_radius_m = 0.25;
  NormalEstimator normals(p.normal_radius_m);
  normals.update(grid, created);
  IncrementalSegmenter smooth(p);
  ev.clear();
  smooth.grow(grid, normals.affected(), &normals, &ev);
  EXPECT_EQ(smooth.num_segments(), 2u);
}

// Reference §14.6: the normal estimator on its two clouds.
TEST(ReferenceNormalCases, IsolatedPlanarAndIncremental) {
  PointSet a{{{0, 0, 0}, {0.25f, 0, 0}, {0, 0.1f, 0}, {-0.25f, 0, 0}, {0, -0.1f, 0}, {1, 1, 0}}};
  NormalEstimator ne(0.5);
  ne.update(a, {0, 1, 2, 3, 4, 5});
  EXPECT_TRUE(std::isnan(ne.normal(5).x()) && std::isnan(ne.curvature(5)));
  EXPECT_TRUE(ne.normal(0).isApprox(Eigen::Vector3f(0, 0, 1), 1e-6f));
  PointSet b{{{0, 0, 0}, {0.25f, 0, 0}, {0, 0.1f, 0}, {1, 1, 0}, {0, 0, 0.4f}, {0, 0, -0.4f}, {1.2f, 1, 0}, {1, 1.2f, 0}}};
  ne.update(b, {4, 5, 6, 7});
  // The reference keeps evicted neighbours in its running sums and gets exactly
  // (0, 1, 0); we recompute from the current neighbourhood, whose remaining
  // asymmetric points tilt the normal by 6.7 degrees, still along y.
  EXPECT_GT(ne.normal(0).dot(Eigen::Vector3f(0, 1, 0)), 0.99f) << ne.normal(0).transpose();
}

}  // namespace
}  // namespace segmap
