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


// The duplicate filter compared against every pair, as the reference does it,
// on random streams of upserts (new segments, and old ones grown or moved),
// erasures and filter calls over several robots: the same ids removed and the
// same map every time.
std::vector<SegmentId> every_pair_filter(std::map<SegmentId, MapSegment>* segments, float distance) {
  std::vector<SegmentId> remove;
  std::map<int, std::vector<MapSegment*>> by_robot;
  for (auto& [id, s] : *segments) by_robot[s.robot].push_back(&s);
  for (auto& [robot, list] : by_robot) {
    std::sort(list.begin(), list.end(), [](const MapSegment* a, const MapSegment* b) { return a->time < b->time; });
    std::vector<bool> gone(list.size(), false);
    for (size_t i = 0; i < list.size(); ++i) {
      if (gone[i]) continue;
      for (size_t j = i + 1; j < list.size(); ++j) {
        if (gone[j] || (list[i]->centroid - list[j]->centroid).squaredNorm() > distance * distance) continue;
        list[i]->descriptor = list[j]->descriptor;
        list[i]->semantic = list[j]->semantic;
        gone[j] = true;
        remove.push_back(list[j]->id);
      }
    }
  }
  for (SegmentId id : remove) segments->erase(id);
  return remove;
}

TEST(TargetMap, DuplicateFilterOnChangesEqualsEveryPairOnRandomStreams) {
  for (int seed = 0; seed < 40; ++seed) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> where(0.f, 30.f), shift(-1.5f, 1.5f);
    MatchingParams p;
    TargetMap map(p);
    std::map<SegmentId, MapSegment> reference;
    SegmentId next = 1;
    double time = 0;
    size_t removed_total = 0;
    for (int step = 0; step < 300; ++step) {
      const int op = static_cast<int>(rng() % 10);
      if (op < 5 || reference.empty()) {  // a new segment
        MapSegment s{next++, static_cast<int>(rng() % 3), time += 0.1 * (rng() % 3), {where(rng), where(rng), 0.f},
                     {static_cast<float>(rng() % 100)}, static_cast<int>(rng() % 3), 100};
        map.upsert(s);
        reference[s.id] = s;
      } else if (op < 7) {  // an old one seen again: moved a little, newer
        auto it = std::next(reference.begin(), static_cast<long>(rng() % reference.size()));
        MapSegment s = it->second;
        s.centroid += Eigen::Vector3f(shift(rng), shift(rng), 0.f);
        s.time = time += 0.1;
        s.descriptor = {static_cast<float>(rng() % 100)};
        map.upsert(s);
        it->second = s;
      } else if (op < 8) {  // merged away
        auto it = std::next(reference.begin(), static_cast<long>(rng() % reference.size()));
        map.erase(it->first);
        reference.erase(it);
      } else {
        const auto got = map.filter_duplicates();
        const auto want = reference.size() > 2 ? every_pair_filter(&reference, 2.0f) : std::vector<SegmentId>{};
        ASSERT_EQ(got, want) << "seed " << seed << " step " << step;
        removed_total += got.size();
      }
      ASSERT_EQ(map.size(), reference.size());
    }
    for (const auto& [id, s] : reference) {
      const MapSegment* m = map.find(id);
      ASSERT_NE(m, nullptr);
      EXPECT_EQ(m->descriptor, s.descriptor);
      EXPECT_EQ(m->semantic, s.semantic);
    }
    EXPECT_GT(removed_total, 0u) << "seed " << seed << ": the streams make duplicates";
  }
}

}  // namespace
}  // namespace segmap
