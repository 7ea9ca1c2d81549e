// Recognizers: the reference's test cases (§14.2-14.5) with their data and
// expectations, then properties on random scenes with a known transform.
#include <algorithm>
#include <random>
#include <set>

#include "core/recognition/recognition.hpp"
#include "test_support.hpp"

namespace segmap {
namespace {

Match m(SegmentId s, SegmentId t, Eigen::Vector3f a, Eigen::Vector3f b) { return {s, t, a, b}; }
using IdPairs = std::set<std::pair<SegmentId, SegmentId>>;

std::vector<Match> no_cluster() {
  return {m(1, 11, {2, 0, 0}, {5, 0, 0}), m(1, 12, {2, 0, 0}, {8, 0, 0}), m(2, 13, {4, 0, 0}, {10, 0, 0}),
          m(3, 14, {6, 0, 0}, {150, 0, 0})};
}
std::vector<Match> one_cluster() {
  auto v = no_cluster();
  v.push_back(m(4, 15, {3, 0, 1}, {9, 1, 0}));
  v.push_back(m(5, 16, {16, 0, 0}, {160.5f, 0, 0}));
  return v;
}
std::vector<Match> two_clusters() {
  return {m(1, 11, {2, 0, 0}, {5, 0, 0}),        m(1, 12, {2, 0, 0}, {8, 0, 0}),
          m(2, 13, {4, 0, 0}, {10, 0, 0}),       m(3, 14, {6, 0, 0}, {150, 0, 0}),
          m(6, 17, {0, 36.3f, 0}, {0, 0, 75}),   m(4, 15, {3, 0, 1}, {9, 1, 0}),
          m(9, 20, {2.1f, 0, 0}, {8.1f, 0, 0}),  m(7, 18, {0, 11, 0}, {0, 0, 50}),
          m(5, 16, {16, 0, 0}, {160.5f, 0, 0}),  m(8, 19, {0, 31.1f, 0}, {0, 0, 70})};
}
std::vector<Match> pcl_fail() {
  return {m(1, 11, {5, -10, 0}, {55, 60, 0}), m(2, 12, {0, 0, 0}, {50, 50, 0}), m(5, 15, {10, 0, 1}, {60, 50, 0}),
          m(3, 13, {0, 10, 0}, {50, 60, 0}), m(4, 14, {10, 10, 0}, {60, 60, 0})};
}
std::vector<Match> pcl_success() {
  return {m(3, 13, {0, 10, 0}, {50, 60, 0}), m(4, 14, {10, 10, 0}, {60, 60, 0}), m(2, 12, {0, 0, 0}, {50, 50, 0}),
          m(5, 15, {10, 0, 1}, {60, 50, 0}), m(1, 11, {5, -10, 0}, {55, 60, 0})};
}

// The reference tests' recognizer: resolution 1 m, min 3, model radius 15 m.
RecognizerParams test_params(RecognizerParams::Kind kind) {
  RecognizerParams p;
  p.kind = kind;
  p.resolution_m = 1.0;
  p.min_cluster_size = 3;
  p.local_map_radius_m = 15.0;
  p.max_consistency_distance_for_caching_m = 10.0;
  return p;
}

void expect_clusters(const std::vector<Recognition>& got, const std::vector<IdPairs>& want) {
  ASSERT_EQ(got.size(), want.size());
  for (size_t k = 0; k < got.size(); ++k) {
    IdPairs pairs;
    for (const auto& x : got[k].matches) pairs.insert({x.source, x.target});
    EXPECT_EQ(pairs, want[k]) << "cluster " << k;
  }
}

const IdPairs kOne = {{1, 12}, {2, 13}, {4, 15}};
const IdPairs kTwoA = {{1, 12}, {2, 13}, {4, 15}, {9, 20}};
const IdPairs kTwoB = {{6, 17}, {7, 18}, {8, 19}};
const IdPairs kClique = {{3, 13}, {4, 14}, {2, 12}, {5, 15}};

TEST(ReferenceGreedyRecognizer, AllFiveDataSets) {
  const auto p = test_params(RecognizerParams::Kind::kGreedy);
  expect_clusters(recognize_greedy(no_cluster(), p), {});
  expect_clusters(recognize_greedy(one_cluster(), p), {kOne});
  expect_clusters(recognize_greedy(two_clusters(), p), {kTwoA, kTwoB});
  expect_clusters(recognize_greedy(pcl_fail(), p), {{{1, 11}, {2, 12}, {5, 15}}});  // greedy misses the clique
  expect_clusters(recognize_greedy(pcl_success(), p), {kClique});
}

TEST(ReferencePartitionedRecognizer, AllFiveDataSets) {
  const auto p = test_params(RecognizerParams::Kind::kPartitioned);
  expect_clusters(recognize_partitioned(no_cluster(), p), {});
  expect_clusters(recognize_partitioned(one_cluster(), p), {kOne});
  expect_clusters(recognize_partitioned(two_clusters(), p), {kTwoA});  // one maximum clique only
  expect_clusters(recognize_partitioned(pcl_fail(), p), {kClique});
  expect_clusters(recognize_partitioned(pcl_success(), p), {kClique});
}

TEST(ReferenceIncrementalRecognizer, DataSetsAndCacheReuse) {
  const auto p = test_params(RecognizerParams::Kind::kIncremental);
  expect_clusters(IncrementalRecognizer(p).recognize(no_cluster()), {});
  expect_clusters(IncrementalRecognizer(p).recognize(one_cluster()), {kOne});
  expect_clusters(IncrementalRecognizer(p).recognize(two_clusters()), {kTwoA});
  IncrementalRecognizer inc(p);
  const auto all = two_clusters();
  inc.recognize(std::vector<Match>(all.begin() + 2, all.end()));
  expect_clusters(inc.recognize(all), {kTwoA});
}

TEST(ReferenceMatchesPartitioner, CellsOfTargetXY) {
  const Eigen::Vector3f kZero = Eigen::Vector3f::Zero();
  std::vector<Match> ms = {m(0, 0, kZero, {-1, 0, -1000}), m(0, 1, kZero, {-4, -2.5f, 0}),
                           m(0, 2, kZero, {-1, 1, 1000}), m(0, 3, kZero, {1.5f, 1, 0})};
  const MatchPartition part = partition_matches(ms, 2.0);
  EXPECT_EQ(part.width, 3);
  EXPECT_EQ(part.height, 2);
  EXPECT_EQ(part.at(0, 0), std::vector<size_t>({1}));
  EXPECT_TRUE(part.at(0, 1).empty());
  EXPECT_TRUE(part.at(0, 2).empty());
  EXPECT_TRUE(part.at(1, 0).empty());
  EXPECT_EQ(part.at(1, 1), std::vector<size_t>({0, 2}));
  EXPECT_EQ(part.at(1, 2), std::vector<size_t>({3}));
}

ConsistencyGraph graph(size_t n, std::initializer_list<std::pair<uint32_t, uint32_t>> edges) {
  ConsistencyGraph g(n);
  for (auto [a, b] : edges) g.add_edge(a, b);
  return g;
}
std::vector<uint32_t> sorted(std::vector<uint32_t> v) {
  std::sort(v.begin(), v.end());
  return v;
}

TEST(ReferenceMaximumClique, FourGraphs) {
  EXPECT_EQ(sorted(find_maximum_clique(graph(4, {{0, 2}, {1, 2}, {1, 3}, {2, 3}}), 3)), std::vector<uint32_t>({1, 2, 3}));
  EXPECT_EQ(sorted(find_maximum_clique(
                graph(8, {{0, 5}, {0, 7}, {1, 3}, {1, 5}, {2, 3}, {2, 4}, {2, 6}, {2, 7}, {3, 4}, {3, 6}, {4, 6}}), 3)),
            std::vector<uint32_t>({2, 3, 4, 6}));
  const auto g3 = graph(21, {{0, 5},   {0, 7},   {0, 9},   {0, 12},  {1, 3},   {1, 6},   {2, 8},   {2, 10},
                             {2, 16},  {3, 6},   {3, 7},   {3, 13},  {3, 15},  {3, 20},  {4, 17},  {5, 7},
                             {5, 12},  {6, 7},   {6, 11},  {7, 12},  {8, 19},  {9, 15},  {9, 17},  {13, 15},
                             {13, 20}, {14, 17}, {15, 17}, {15, 20}, {16, 19}});
  EXPECT_EQ(sorted(find_maximum_clique(g3, 4)), std::vector<uint32_t>({3, 13, 15, 20}));
  EXPECT_TRUE(find_maximum_clique(g3, 5).empty());
}

// ---- Properties on random scenes ----

TEST(RecognitionProperties, FindsTheTrueTransformAmongOutliers) {
  for (int seed = 0; seed < 25; ++seed) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> u(-40.f, 40.f), yaw(-3.1f, 3.1f);
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() = Eigen::AngleAxisd(yaw(rng), Eigen::Vector3d::UnitZ()).toRotationMatrix();
    T.translation() = Eigen::Vector3d(u(rng), u(rng), 0.1 * u(rng));
    std::vector<Match> ms;
    std::normal_distribution<float> noise(0.f, 0.05f);
    for (int i = 0; i < 10; ++i) {  // true correspondences, centroid noise 5 cm
      const Eigen::Vector3f a(u(rng), u(rng), 0.05f * u(rng));
      const Eigen::Vector3f b = (T * a.cast<double>()).cast<float>() + Eigen::Vector3f(noise(rng), noise(rng), noise(rng));
      ms.push_back(m(i + 1, 100 + i, a, b));
    }
    for (int i = 0; i < 60; ++i)  // outliers
      ms.push_back(m(1000 + i, 2000 + i, {u(rng), u(rng), 0.f}, {u(rng), u(rng), 0.f}));
    std::shuffle(ms.begin(), ms.end(), rng);
    for (auto kind : {RecognizerParams::Kind::kGreedy, RecognizerParams::Kind::kPartitioned,
                      RecognizerParams::Kind::kIncremental}) {
      RecognizerParams p;
      p.kind = kind;
      Recognizer r(p);
      const auto rec = r.recognize(ms);
      ASSERT_FALSE(rec.empty()) << "seed " << seed;
      size_t true_ones = 0;
      for (const auto& x : rec[0].matches) true_ones += x.source < 1000;
      EXPECT_GE(true_ones, 7u) << "seed " << seed;
      EXPECT_LT((rec[0].transform.translation() - T.translation()).norm(), 0.3) << "seed " << seed;
      EXPECT_LT(Eigen::AngleAxisd(rec[0].transform.linear().transpose() * T.linear()).angle(), 0.02) << "seed " << seed;
    }
  }
}

TEST(RecognitionProperties, IncrementalAgreesWithPartitionedAcrossCalls) {
  // Matches arrive in growing sets, as frame after frame: the cached recognizer
  // must find the same clique as a fresh exhaustive one.
  for (int seed = 0; seed < 10; ++seed) {
    std::mt19937 rng(100 + seed);
    std::uniform_real_distribution<float> u(-60.f, 60.f);
    std::vector<Match> all;
    const Eigen::Vector3f shift(u(rng), u(rng), 0);
    for (int i = 0; i < 12; ++i) {
      const Eigen::Vector3f a(u(rng) * 0.3f, u(rng) * 0.3f, 0);
      all.push_back(m(i + 1, 100 + i, a, a + shift));
    }
    for (int i = 0; i < 100; ++i) all.push_back(m(1000 + i, 3000 + i, {u(rng), u(rng), 0}, {u(rng), u(rng), 0}));
    std::shuffle(all.begin(), all.end(), rng);
    RecognizerParams p;
    IncrementalRecognizer inc(p);
    for (size_t n = 20; n <= all.size(); n += 23) {
      const std::vector<Match> now(all.begin(), all.begin() + static_cast<long>(n));
      const auto a = inc.recognize(now);
      const auto b = recognize_partitioned(now, p);
      ASSERT_EQ(a.size(), b.size()) << "seed " << seed << " n " << n;
      if (!a.empty()) {
        EXPECT_EQ(a[0].matches.size(), b[0].matches.size()) << "seed " << seed << " n " << n;
      }
    }
  }
}

}  // namespace
}  // namespace segmap
