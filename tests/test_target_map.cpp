// The target map (core/matching/target_map): kNN against brute force for every
// index kind, through inserts, updates and erasures; duplicates of one robot.
#include <map>
#include <random>

#include "core/matching/target_map.hpp"
#include "test_support.hpp"

namespace segmap {
namespace {
TEST(TargetMap, KnnEqualsBruteForceForEveryIndexKind) {
  for (int dim : {7, 64})
    for (int n : {100, 3000}) {  // linear search, and (7-d, 3000) a kd-tree
      std::mt19937 rng(dim * 1000 + n);
      std::uniform_real_distribution<float> u(0, 1);
      MatchingParams p;
      p.exclude_vehicles = true;
      TargetMap map(p);
      std::vector<std::vector<float>> rows;
      for (int i = 0; i < n; ++i) {
        MapSegment s;
        s.id = i + 1;
        s.descriptor.resize(dim);
        for (auto& v : s.descriptor) v = u(rng);
        s.semantic = i % 10 == 0 ? kSemanticVehicle : 0;  // vehicles stay out
        rows.push_back(s.descriptor);
        map.upsert(s);
      }
      for (int q = 0; q < 20; ++q) {
        std::vector<float> query(dim);
        for (auto& v : query) v = u(rng);
        std::vector<std::pair<float, SegmentId>> truth;
        for (int i = 0; i < n; ++i) {
          if (i % 10 == 0) continue;
          float d = 0;
          for (int k = 0; k < dim; ++k) d += (rows[i][k] - query[k]) * (rows[i][k] - query[k]);
          truth.push_back({d, i + 1});
        }
        std::sort(truth.begin(), truth.end());
        std::vector<Neighbour> got;
        map.knn(query, 10, &got);
        ASSERT_EQ(got.size(), 10u);
        for (int k = 0; k < 10; ++k) EXPECT_EQ(got[k].id, truth[k].second) << "dim " << dim << " n " << n;
      }
    }
}

TEST(TargetMap, IncrementalIndexStaysExactThroughInsertsUpdatesAndErasures) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<float> u(0, 1);
  MatchingParams p;
  TargetMap map(p);
  std::map<SegmentId, std::vector<float>> truth;
  SegmentId next = 1;
  auto random_descriptor = [&] {
    std::vector<float> d(7);
    for (auto& v : d) v = u(rng);
    return d;
  };
  for (int round = 0; round < 40; ++round) {
    // Mostly inserts, some updates and erasures, as a growing map sees them.
    for (int op = 0; op < 150; ++op) {
      const double r = u(rng);
      if (r < 0.75 || truth.empty()) {
        const SegmentId id = next++;
        truth[id] = random_descriptor();
        map.upsert({id, 0, 0.0, Eigen::Vector3f::Zero(), truth[id], 0, 10});
      } else {
        auto it = truth.begin();
        std::advance(it, static_cast<long>(rng() % truth.size()));
        if (r < 0.9) {
          it->second = random_descriptor();
          map.upsert({it->first, 0, 0.0, Eigen::Vector3f::Zero(), it->second, 0, 10});
        } else {
          map.erase(it->first);
          truth.erase(it);
        }
      }
    }
    for (int q = 0; q < 5; ++q) {
      const auto query = random_descriptor();
      std::vector<std::pair<float, SegmentId>> want;
      for (const auto& [id, d] : truth) {
        float s = 0;
        for (int k = 0; k < 7; ++k) s += (d[k] - query[k]) * (d[k] - query[k]);
        want.push_back({s, id});
      }
      std::sort(want.begin(), want.end());
      std::vector<Neighbour> got;
      map.knn(query, 20, &got);
      ASSERT_EQ(got.size(), std::min<size_t>(20, want.size()));
      for (size_t k = 0; k < got.size(); ++k) ASSERT_EQ(got[k].id, want[k].second) << "round " << round;
    }
  }
}

TEST(TargetMap, DuplicatesOfOneRobotMergeKeepingTheOlderGeometry) {
  MatchingParams p;
  TargetMap map(p);
  map.upsert({1, 0, 10.0, {0, 0, 0}, {1, 0}, 0, 100});
  map.upsert({2, 0, 20.0, {1.5f, 0, 0}, {0, 1}, 2, 120});  // within 2 m, newer
  map.upsert({3, 1, 20.0, {0.5f, 0, 0}, {5, 5}, 0, 80});   // another robot's frame: untouched
  map.upsert({4, 0, 30.0, {10, 0, 0}, {9, 9}, 0, 50});
  const auto removed = map.filter_duplicates();
  EXPECT_EQ(removed, std::vector<SegmentId>({2}));
  ASSERT_NE(map.find(1), nullptr);
  EXPECT_EQ(map.find(1)->descriptor, std::vector<float>({0, 1}));  // the newer description
  EXPECT_EQ(map.find(1)->semantic, 2);
  EXPECT_NE(map.find(3), nullptr);
  EXPECT_EQ(map.size(), 3u);
}

}  // namespace
}  // namespace segmap
