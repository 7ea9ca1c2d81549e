// The evaluation's measures on inputs whose answer is known: AUC against a
// brute-force count, ROC and neighbour ranks with perfect and random
// descriptors, the reconstruction score, decoding geometry, and segments
// tracked across the real scans.
#include <cmath>
#include <random>

#include "core/description/preprocess.hpp"
#include "core/io/scan_source.hpp"
#include "test_support.hpp"
#include "tools/eval/eval.hpp"

namespace segmap::eval {
namespace {

TEST(Eval, AucEqualsTheFractionOfCorrectlyOrderedPairs) {
  std::mt19937_64 rng(1);
  std::normal_distribution<float> g(0.f, 1.f);
  for (int trial = 0; trial < 50; ++trial) {
    std::vector<float> pos(1 + rng() % 40), neg(1 + rng() % 60);
    const float shift = 0.1f * float(trial % 10);
    for (auto& p : pos) p = std::round(4 * g(rng)) / 4;  // ties happen
    for (auto& n : neg) n = std::round(4 * (g(rng) + shift)) / 4;
    double brute = 0;
    for (float p : pos)
      for (float n : neg) brute += p < n ? 1.0 : p == n ? 0.5 : 0.0;
    EXPECT_NEAR(auc_of(pos, neg), brute / double(pos.size() * neg.size()), 1e-12);
  }
  EXPECT_EQ(auc_of({1, 2}, {3, 4}), 1.0);
  EXPECT_EQ(auc_of({3, 4}, {1, 2}), 0.0);
}

// Objects seen on two passes (runs), 30 m apart from each other.
dataset::Dataset two_pass_world(int objects, int views) {
  dataset::Dataset d;
  d.sources = {"pass 1", "pass 2"};
  uint32_t seq = 0;
  for (int run = 0; run < 2; ++run)
    for (int o = 0; o < objects; ++o, ++seq)
      for (int v = 0; v < views; ++v) {
        dataset::Observation ob;
        ob.sequence = seq;
        ob.view = v;
        ob.object = o + 1;
        ob.run = static_cast<uint16_t>(run);
        ob.time = 10.0 * v;
        ob.centroid = Eigen::Vector3f(30.f * o, 0, 0);
        ob.points.assign(10 * (v + 1), ob.centroid);
        d.observations.push_back(ob);
      }
  return d;
}

TEST(Eval, PerfectDescriptorsScoreOneAndRandomOnesAHalf) {
  const auto d = two_pass_world(20, 4);
  Descriptors perfect, noise;
  perfect.dim = noise.dim = 8;
  std::mt19937_64 rng(2);
  std::normal_distribution<float> g(0.f, 1.f);
  std::vector<std::array<float, 8>> code(21);
  for (auto& c : code)
    for (auto& v : c) v = 10 * g(rng);
  for (const auto& o : d.observations)
    for (int k = 0; k < 8; ++k) {
      perfect.values.push_back(code[o.object][k] + 0.01f * g(rng));
      noise.values.push_back(g(rng));
    }
  RocParams p;
  p.negatives_per_positive = 100;
  const auto corr = dataset::correspondences(d);
  const Roc good = roc(d, perfect, corr, p), bad = roc(d, noise, corr, p);
  EXPECT_EQ(good.positives, 20u * 4 * 4);
  EXPECT_EQ(good.negatives, good.positives * 100);
  EXPECT_GT(good.auc, 0.999);
  EXPECT_NEAR(bad.auc, 0.5, 0.05);
  // By the less complete view: views 1..4 of 4 are a quarter, half, ... of the last.
  ASSERT_EQ(good.quarter_positives.size(), 4u);
  size_t in_quarters = 0;
  for (size_t q = 0; q < 4; ++q) {
    // Pairs whose less complete view is view q: (4 - q)^2 - (3 - q)^2 per correspondence.
    EXPECT_EQ(good.quarter_positives[q], 20u * size_t((4 - q) * (4 - q) - (3 - q) * (3 - q))) << q;
    EXPECT_GT(good.quarter_auc[q], 0.999);
    EXPECT_NEAR(bad.quarter_auc[q], 0.5, 0.08);
    in_quarters += good.quarter_positives[q];
  }
  EXPECT_EQ(in_quarters, good.positives);
  for (size_t i = 1; i < good.fpr.size(); ++i) {
    EXPECT_GE(good.fpr[i], good.fpr[i - 1]);
    EXPECT_GE(good.tpr[i], good.tpr[i - 1]);
  }
  for (const auto& s : neighbours_needed(d, perfect, corr)) EXPECT_EQ(s.rank, 1u);
  const auto random_ranks = neighbours_needed(d, noise, corr);
  ASSERT_EQ(random_ranks.size(), 2u * 20 * 4);
  double mean = 0;
  for (const auto& s : random_ranks) {
    EXPECT_GT(s.completeness, 0.0);
    EXPECT_LE(s.completeness, 1.0);
    mean += double(s.rank) / double(random_ranks.size());
  }
  EXPECT_GT(mean, 8.0);  // about half of the 39 other references
}

std::vector<Eigen::Vector3f> surface_segment(std::mt19937_64& rng) {
  // A box-like facade with a wing: points on surfaces, like voxel centroids.
  std::uniform_real_distribution<float> u(0.f, 1.f);
  const float w = 1 + 6 * u(rng), h = 0.5f + 3 * u(rng);
  std::vector<Eigen::Vector3f> pts;
  for (int i = 0; i < 3000; ++i) {
    const float a = u(rng), b = u(rng);
    pts.emplace_back(10 + w * a, 5 + (i % 3 == 0 ? 2 * b : 0.f), h * (i % 3 == 0 ? u(rng) : b));
  }
  return pts;
}

TEST(Eval, StandardisedDescriptorsHaveMeanZeroAndSpreadOneValueByValue) {
  std::mt19937_64 rng(3);
  for (int trial = 0; trial < 20; ++trial) {
    Descriptors d;
    d.dim = 1 + static_cast<int>(rng() % 8);
    const size_t n = 2 + rng() % 50;
    std::vector<float> centre(d.dim), size(d.dim);
    for (int k = 0; k < d.dim; ++k) {
      centre[k] = std::uniform_real_distribution<float>(-100.f, 100.f)(rng);
      size[k] = k == 0 ? 0.f : std::uniform_real_distribution<float>(0.01f, 50.f)(rng);  // value 0 never moves
    }
    for (size_t i = 0; i < n; ++i)
      for (int k = 0; k < d.dim; ++k) d.values.push_back(centre[k] + size[k] * std::normal_distribution<float>()(rng));
    const Descriptors s = standardized(d);
    ASSERT_EQ(s.values.size(), d.values.size());
    for (int k = 0; k < d.dim; ++k) {
      double mean = 0, square = 0;
      for (size_t i = 0; i < n; ++i) mean += s.values[i * d.dim + k] / double(n);
      for (size_t i = 0; i < n; ++i) square += std::pow(s.values[i * d.dim + k] - mean, 2) / double(n);
      EXPECT_NEAR(mean, 0.0, 1e-4) << "trial " << trial << " value " << k;
      EXPECT_NEAR(std::sqrt(square), k == 0 ? 0.0 : 1.0, 1e-3) << "trial " << trial << " value " << k;
    }
  }
}

// The learned scale given to another descriptor: every value divided by its
// spread within the training classes (the independent computation), a value
// that never moves within a class left as it is.
TEST(Eval, ScaledWithinClassesDividesEachValueByItsTrainingSpread) {
  std::mt19937_64 rng(4);
  for (int trial = 0; trial < 20; ++trial) {
    SCOPED_TRACE("trial " + std::to_string(trial));
    Descriptors training, d;
    training.dim = d.dim = 2 + static_cast<int>(rng() % 7);
    const size_t n = 10 + rng() % 200, m = 1 + rng() % 30;
    std::vector<int> classes(n);
    for (size_t i = 0; i < n; ++i) {
      classes[i] = static_cast<int>(i % 5) - 1;  // -1: no class
      for (int k = 0; k < d.dim; ++k)  // value 0 is the same within a class
        training.values.push_back(10.f * classes[i] + (k == 0 ? 0.f : k * std::normal_distribution<float>()(rng)));
    }
    for (size_t i = 0; i < m * d.dim; ++i) d.values.push_back(std::uniform_real_distribution<float>(-9, 9)(rng));
    std::vector<double> spread;
    test::within_spread(training.values, classes, d.dim, &spread);
    const Descriptors s = scaled_within_classes(d, training, classes);
    ASSERT_EQ(s.values.size(), d.values.size());
    for (size_t i = 0; i < m; ++i)
      for (int k = 0; k < d.dim; ++k) {
        const float want = k == 0 ? d.values[i * d.dim] : static_cast<float>(d.values[i * d.dim + k] / spread[k]);
        EXPECT_NEAR(s.values[i * d.dim + k], want, 1e-4f * std::abs(want) + 1e-6f) << "row " << i << " value " << k;
      }
  }
}

TEST(Eval, ReconstructionScoreAndDecodingGeometry) {
  std::mt19937_64 rng(3);
  for (int trial = 0; trial < 20; ++trial) {
    const auto pts = surface_segment(rng);
    EXPECT_DOUBLE_EQ(reconstruction_score(pts, pts, 0.1f), 1.0);
    std::vector<Eigen::Vector3f> far = pts;
    for (auto& p : far) p.x() += 100;
    EXPECT_DOUBLE_EQ(reconstruction_score(pts, far, 0.1f), 0.0);
    EXPECT_DOUBLE_EQ(reconstruction_score(pts, {}, 0.1f), 0.0);
    // The two directions apart: a decoder that gives back half of the
    // segment misses half of it and invents nothing; one that adds the
    // segment again far away invents half and misses nothing.
    const std::vector<Eigen::Vector3f> half(pts.begin(), pts.begin() + pts.size() / 2);
    const ReconstructionMatch missing = reconstruction_match(pts, half, 1e-6f);
    EXPECT_DOUBLE_EQ(missing.decoded_supported, 1.0);
    EXPECT_NEAR(missing.original_covered, 0.5, 0.01) << "trial " << trial;
    std::vector<Eigen::Vector3f> doubled = pts;
    doubled.insert(doubled.end(), far.begin(), far.end());
    const ReconstructionMatch invented = reconstruction_match(pts, doubled, 0.1f);
    EXPECT_DOUBLE_EQ(invented.original_covered, 1.0);
    EXPECT_DOUBLE_EQ(invented.decoded_supported, 0.5);
    EXPECT_DOUBLE_EQ(invented.score(), 0.75);
    // A perfect decoder (probability = the input occupancy) gives back the
    // segment within a voxel.
    kernels::SegmentGrid grid;
    const Alignment a = preprocess_segment(pts, &grid);
    std::vector<float> prob(grid.occupancy.begin(), grid.occupancy.end());
    std::vector<Eigen::Vector3f> decoded;
    decoded_points(a, prob.data(), 0.75f, &decoded);
    EXPECT_EQ(decoded.size(), size_t(grid.occupied));
    const float voxel = a.fit.cwiseQuotient(Eigen::Vector3f(31, 31, 15)).maxCoeff();
    EXPECT_GT(reconstruction_score(pts, decoded, voxel), 0.95) << "trial " << trial;
  }
}

TEST(Eval, SegmentsAreTrackedAcrossTheRealScans) {
  SEGMAP_REQUIRE_SHARED("data/mulls_demo_16scans/demo_data/pcd");
  auto loaded = io::load_scans({test::shared_path("data/mulls_demo_16scans/demo_data/pcd")});
  ASSERT_TRUE(loaded.ok()) << loaded.error();
  const std::vector<PointCloud>& scans = *loaded;
  const auto tracks = track_segments(scans, FrontEndParams{});
  std::map<uint32_t, std::set<uint16_t>> scans_of;
  for (const auto& o : tracks.observations) scans_of[o.object].insert(o.run);
  size_t long_tracks = 0;
  for (const auto& [t, s] : scans_of) long_tracks += s.size() >= 4;
  // One segment per track and scan, consecutive.
  for (const auto& [t, s] : scans_of) EXPECT_EQ(size_t(*s.rbegin() - *s.begin() + 1), s.size()) << "track " << t;
  std::cout << "[measured] " << tracks.observations.size() << " views in " << scans.size() << " real scans, " << scans_of.size()
            << " tracks, " << long_tracks << " seen in 4+ scans\n";
  EXPECT_GE(long_tracks, 5u);
  const TrackRanks r = track_ranks(tracks, eigen_descriptors(tracks));
  EXPECT_GT(r.views, 20u);
  EXPECT_GE(r.top5, r.top1);
  EXPECT_GT(r.mean_reciprocal_rank, 0.2);  // far better than chance among ~100 other views
}

TEST(Eval, SegmentsOfTheAccumulatedRealMapKeepTheirIds) {
  SEGMAP_REQUIRE_SHARED("data/mulls_demo_16scans/demo_data/pcd");
  auto loaded = io::load_scans({test::shared_path("data/mulls_demo_16scans/demo_data/pcd")});
  ASSERT_TRUE(loaded.ok()) << loaded.error();
  const std::vector<PointCloud>& scans = *loaded;
  const auto tracks = track_segments_with_odometry(scans, FrontEndParams{}, IcpOdometryParams{});
  std::map<uint32_t, std::set<uint16_t>> scans_of;
  for (const auto& o : tracks.observations) scans_of[o.object].insert(o.run);
  size_t multi = 0;
  for (const auto& [t, s] : scans_of) multi += s.size() >= 2;
  const TrackRanks r = track_ranks(tracks, eigen_descriptors(tracks));
  std::cout << "[measured] accumulated real map: " << tracks.observations.size() << " views of " << scans_of.size()
            << " segments, " << multi << " described in 2+ scans; eigen top-1 " << r.top1 << "\n";
  EXPECT_GE(multi, 10u);
  EXPECT_GT(r.views, 30u);
  EXPECT_GT(r.mean_reciprocal_rank, 0.3);
}

}  // namespace
}  // namespace segmap::eval
