// The dynamic voxel grid: the reference's test cases (§14.1) with their inputs
// and expectations, then properties against brute force on random inputs.
#include <map>
#include <random>
#include <set>

#include "core/local_map/dynamic_voxel_grid.hpp"
#include "test_support.hpp"

namespace segmap {
namespace {

PointCloud cloud(std::initializer_list<std::array<float, 3>> pts) {
  PointCloud c;
  for (const auto& p : pts) c.push_back(p[0], p[1], p[2]);
  return c;
}

// Reference grids: voxel 1 m; "small" 8x8x4 voxels centred on the origin, min 2;
// "shifted" the same with origin (1, -2, 0); "big" min 3. Our cells are signed,
// so the reference's unsigned voxel index v maps to our cell v - N/2.
struct ReferenceGrids : ::testing::Test {
  DynamicVoxelGrid big{1.0, 3};
  DynamicVoxelGrid small{1.0, 2};
  DynamicVoxelGrid shifted{1.0, 2, Eigen::Vector3d(1, -2, 0)};
  PointCloud insert_1 = cloud({{0.2f, 1.5f, 0.1f}, {0.8f, 0.7f, 0.9f}, {0.5f, 0.6f, 0.3f}, {1.3f, 0.1f, 1.6f}});
  PointCloud insert_2 = cloud({{0.4f, 0.7f, 0.2f}, {1.3f, 0.3f, 1.6f}, {1.3f, 0.1f, -1.2f}});
  PointCloud insert_3 = cloud({{0.4f, 0.2f, 0.2f}});
  PointCloud big_1 = cloud({{3.5f, -6.2f, 0.7f}, {10.0f, 3.2f, 4.7f}, {-34.5f, 37896.1f, 234.2f},
                            {-34.5f, 37895.9f, 234.2f}, {0.5f, 0.2f, 0.7f}, {0.4f, 1.2f, 0.5f},
                            {-34.4f, 37896.1f, 234.5f}, {10.3f, 3.7f, 4.3f}, {10.3f, 3.7f, 4.3f},
                            {0.6f, 0.4f, 0.7f}, {0.1f, 0.4f, 0.7f}, {0.6f, 0.4f, 0.9f},
                            {-34.3f, 37895.9f, 234.2f}, {-34.5f, 37895.9f, 234.9f}, {0.4f, 1.2f, 0.9f}});
  PointCloud big_2 = cloud({{-34.1f, 37896.6f, 234.64f}, {0.5f, 0.2f, 0.7f}, {3.5f, -6.2f, 0.7f},
                            {-500.2f, 33.2f, 4.7f}, {-500.5f, 33.6f, 4.9f}});
  std::vector<Slot> created, removed;
};

Eigen::Vector3i ref_voxel(int x, int y, int z) { return {x - 4, y - 4, z - 2}; }

TEST_F(ReferenceGrids, CreationIsEmpty) {
  EXPECT_EQ(big.num_active(), 0u);
  EXPECT_EQ(big.num_inactive(), 0u);
}

TEST_F(ReferenceGrids, IndexOf) {
  EXPECT_EQ(small.cell_of({-3.5f, -3.5f, -1.5f}), ref_voxel(0, 0, 0));  // key 0x00
  EXPECT_EQ(small.cell_of({2.2f, -1.5f, 1.8f}), ref_voxel(6, 2, 3));    // key 0xD6
  EXPECT_EQ(small.cell_of({3.0f, 0.0f, -2.0f}), ref_voxel(7, 4, 0));    // key 0x27
}

TEST_F(ReferenceGrids, IndexOfWithOffset) {
  EXPECT_EQ(shifted.cell_of({-2.5f, -5.5f, -1.5f}), ref_voxel(0, 0, 0));
  EXPECT_EQ(shifted.cell_of({3.2f, -3.5f, 1.8f}), ref_voxel(6, 2, 3));
  EXPECT_EQ(shifted.cell_of({4.0f, -2.0f, -2.0f}), ref_voxel(7, 4, 0));
}

TEST_F(ReferenceGrids, IndexOfBigGrid) {
  EXPECT_NE(DynamicVoxelGrid::key_of(big.cell_of({-34.5f, 37896.1f, 234.2f})),
            DynamicVoxelGrid::key_of(big.cell_of({-34.5f, 37895.9f, 234.2f})));
  EXPECT_EQ(DynamicVoxelGrid::key_of(big.cell_of({0.1f, 0.4f, 0.7f})),
            DynamicVoxelGrid::key_of(big.cell_of({0.6f, 0.4f, 0.7f})));
}

TEST_F(ReferenceGrids, OneInsert) {
  shifted.insert(insert_1, &created);
  ASSERT_EQ(shifted.num_active(), 1u);
  EXPECT_EQ(shifted.num_inactive(), 2u);
  ASSERT_EQ(created.size(), 1u);
  EXPECT_EQ(created[0], shifted.active_slots()[0]);
  EXPECT_TRUE(shifted.centroid(created[0]).isApprox(Eigen::Vector3f(0.65f, 0.65f, 0.6f), 1e-3f));
}

TEST_F(ReferenceGrids, VoxelKeepsItsSlotSoFieldsArePreserved) {
  // The reference keeps extra per-voxel fields when a voxel gains points; here
  // such fields live in arrays indexed by slot, so the slot must not change.
  shifted.insert(insert_1, &created);
  const Slot s = created[0];
  shifted.insert(insert_3, &created);
  EXPECT_TRUE(created.empty());
  EXPECT_TRUE(shifted.is_active(s));
  EXPECT_EQ(shifted.point_count(s), 3u);
  EXPECT_EQ(shifted.cell_of({0.4f, 0.2f, 0.2f}), shifted.cell_of(shifted.centroid(s)));
}

TEST_F(ReferenceGrids, TwoInsert) {
  shifted.insert(insert_1, &created);
  shifted.insert(insert_2, &created);
  EXPECT_EQ(shifted.num_active(), 2u);
  EXPECT_EQ(shifted.num_inactive(), 2u);
  ASSERT_EQ(created.size(), 1u);  // the voxel that held (1.3, 0.1, 1.6) alone before
  EXPECT_TRUE(shifted.centroid(created[0]).isApprox(Eigen::Vector3f(1.3f, 0.2f, 1.6f), 1e-3f));
}

TEST_F(ReferenceGrids, Remove) {
  shifted.insert(insert_1, &created);
  shifted.insert(insert_2, &created);
  const Slot active_13 = created[0];
  shifted.remove_if([](const Eigen::Vector3f& c) { return c.x() == 1.3f; }, &removed);
  EXPECT_EQ(removed, std::vector<Slot>({active_13}));  // reference flags: [false, true]
  EXPECT_EQ(shifted.num_active(), 1u);
  EXPECT_EQ(shifted.num_inactive(), 1u);
}

TEST_F(ReferenceGrids, Full) {
  big.insert(big_1, &created);
  EXPECT_EQ(big.num_active(), 3u);
  EXPECT_EQ(big.num_inactive(), 3u);
  auto same_voxel_as = [&](std::vector<Eigen::Vector3f> pts) {
    return [&, pts](const Eigen::Vector3f& c) {
      for (const auto& p : pts)
        if (big.cell_of(c) == big.cell_of(p)) return true;
      return false;
    };
  };
  big.remove_if(same_voxel_as({big_1.point(3), big_1.point(5)}), &removed);
  EXPECT_EQ(big.num_active(), 2u);
  EXPECT_EQ(big.num_inactive(), 2u);
  EXPECT_EQ(removed.size(), 1u);
  big.insert(big_2, &created);
  EXPECT_EQ(big.num_active(), 3u);
  EXPECT_EQ(big.num_inactive(), 2u);
  big.remove_if(same_voxel_as({big_1.point(1)}), &removed);
  EXPECT_EQ(big.num_active(), 2u);
  EXPECT_EQ(big.num_inactive(), 2u);
  EXPECT_EQ(removed.size(), 1u);
}

TEST_F(ReferenceGrids, Clear) {
  big.insert(big_1, &created);
  ASSERT_GE(big.num_active(), 1u);
  ASSERT_GE(big.num_inactive(), 1u);
  big.clear();
  EXPECT_EQ(big.num_active(), 0u);
  EXPECT_EQ(big.num_inactive(), 0u);
}

TEST_F(ReferenceGrids, Transform) {
  const Eigen::Vector3d rv(1.0, 0.5, -0.7);
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(rv.norm(), rv.normalized()).toRotationMatrix();
  T.translation() = Eigen::Vector3d(-1.4, 1.3, 0.0);
  const Eigen::Vector3f p(1.2f, -2.3f, 1.9f);
  const Eigen::Vector3f Tp = (T * p.cast<double>()).cast<float>();
  const Eigen::Vector3i original = shifted.cell_of(p);
  ASSERT_NE(original, shifted.cell_of(Tp));  // otherwise the test proves nothing
  shifted.transform(T);
  EXPECT_EQ(shifted.cell_of(Tp), original);
}

// ---- Properties on random inputs, against brute force ----

struct Truth {
  std::map<std::array<int, 3>, std::pair<Eigen::Vector3d, int>> voxels;  // sum, count
};

TEST(VoxelGridProperties, MatchesBruteForceOnRandomBatches) {
  for (int seed = 0; seed < 20; ++seed) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> u(-3.f, 3.f);
    const double v = 0.5;
    const int min_points = 1 + seed % 4;
    DynamicVoxelGrid grid(v, min_points);
    Truth truth;
    std::vector<Slot> created;
    for (int batch = 0; batch < 10; ++batch) {
      PointCloud pts;
      const int n = 50 + static_cast<int>(rng() % 300);
      for (int i = 0; i < n; ++i) pts.push_back(u(rng), u(rng), u(rng));
      std::set<std::array<int, 3>> expect_new;
      for (size_t i = 0; i < pts.size(); ++i) {
        const auto p = pts.point(i);
        const std::array<int, 3> c = {int(std::floor(p.x() / v)), int(std::floor(p.y() / v)), int(std::floor(p.z() / v))};
        auto& e = truth.voxels[c];
        if (e.second == 0) e.first.setZero();
        e.first += p.cast<double>();
        if (++e.second == min_points) expect_new.insert(c);
      }
      grid.insert(pts, &created);
      std::set<std::array<int, 3>> got_new;
      for (Slot s : created) {
        const auto c = grid.cell_of(grid.centroid(s));
        got_new.insert({c.x(), c.y(), c.z()});
      }
      ASSERT_EQ(got_new, expect_new) << "seed " << seed << " batch " << batch;
    }
    size_t active = 0;
    for (const auto& [c, e] : truth.voxels) active += e.second >= min_points;
    ASSERT_EQ(grid.num_active(), active);
    ASSERT_EQ(grid.num_inactive(), truth.voxels.size() - active);
    for (Slot s : grid.active_slots()) {
      const auto c = grid.cell_of(grid.centroid(s));
      const auto& e = truth.voxels.at({c.x(), c.y(), c.z()});
      ASSERT_EQ(grid.point_count(s), static_cast<uint32_t>(e.second));
      ASSERT_TRUE(grid.centroid(s).isApprox((e.first / e.second).cast<float>(), 1e-4f));
    }
  }
}

TEST(VoxelGridProperties, EvictionKeepsExactlyTheCylinder) {
  for (int seed = 0; seed < 10; ++seed) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> u(-60.f, 60.f), uz(-5.f, 15.f);
    DynamicVoxelGrid grid(0.1, 1);
    PointCloud pts;
    for (int i = 0; i < 20000; ++i) pts.push_back(u(rng), u(rng), uz(rng));
    std::vector<Slot> created, removed;
    grid.insert(pts, &created);
    const Eigen::Vector3d robot(u(rng) * 0.3, u(rng) * 0.3, 1.0);
    const double R = 30.0, dz_lo = -2.0, dz_hi = 8.0;
    std::set<Slot> expect_removed;
    for (Slot s : grid.active_slots()) {
      const Eigen::Vector3f c = grid.centroid(s);
      const double d2 = std::pow(c.x() - robot.x(), 2) + std::pow(c.y() - robot.y(), 2);
      const double dz = c.z() - robot.z();
      if (d2 > R * R || dz < dz_lo || dz > dz_hi) expect_removed.insert(s);
    }
    grid.evict(robot, R, dz_lo, dz_hi, &removed);
    ASSERT_EQ(std::set<Slot>(removed.begin(), removed.end()), expect_removed) << "seed " << seed;
    ASSERT_EQ(grid.num_active(), created.size() - expect_removed.size());
    // Freed slots are reused and the grid stays consistent.
    grid.insert(pts, &created);
    ASSERT_EQ(created.size(), expect_removed.size());
  }
}

TEST(VoxelGridProperties, NeighboursMatchBruteForceAlsoAfterTransform) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> u(-2.f, 2.f);
  DynamicVoxelGrid grid(0.1, 1);
  PointCloud pts;
  for (int i = 0; i < 5000; ++i) pts.push_back(u(rng), u(rng), u(rng) * 0.3f);
  std::vector<Slot> created;
  grid.insert(pts, &created);
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(0.7, Eigen::Vector3d(0.2, -0.3, 1).normalized()).toRotationMatrix();
  T.translation() = Eigen::Vector3d(5.3, -2.1, 0.4);
  for (int round = 0; round < 2; ++round) {
    for (int q = 0; q < 200; ++q) {
      const Slot s = grid.active_slots()[rng() % grid.num_active()];
      const Eigen::Vector3f p = grid.centroid(s) + Eigen::Vector3f(u(rng), u(rng), u(rng)) * 0.05f;
      const float r = 0.05f + 0.3f * static_cast<float>(q % 5) / 4.f;
      std::set<Slot> got, expect;
      grid.for_each_neighbor(p, r, [&](Slot n) { got.insert(n); });
      for (Slot a : grid.active_slots())
        if ((grid.centroid(a) - p).norm() <= r) expect.insert(a);
      ASSERT_EQ(got, expect) << "round " << round << " query " << q;
    }
    grid.transform(T);
  }
}

TEST(VoxelGridProperties, PointsBeyondTheAddressableRangeAreCountedNotStored) {
  DynamicVoxelGrid grid(0.1, 1);
  PointCloud pts;
  pts.push_back(1e6f, 0, 0);
  pts.push_back(1, 2, 3);
  std::vector<Slot> created;
  grid.insert(pts, &created);
  EXPECT_EQ(grid.num_active(), 1u);
  EXPECT_EQ(grid.points_out_of_range(), 1u);
}

}  // namespace
}  // namespace segmap
