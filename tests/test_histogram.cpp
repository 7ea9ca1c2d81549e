// Latency histograms: bucket bounds, quantiles within a bucket of the exact
// ones on many random samples, merging, a reader beside the writer thread,
// and the Prometheus text.
#include <algorithm>
#include <random>
#include <sstream>
#include <thread>

#include "core/common/latency_histogram.hpp"
#include "test_support.hpp"

namespace segmap {
namespace {

TEST(LatencyHistogram, BucketsHoldTheirValuesAndAreNarrow) {
  std::mt19937_64 rng(1);
  std::uniform_real_distribution<double> log10(-6.5, 2.5);
  for (int i = 0; i < 100000; ++i) {
    const double v = std::pow(10.0, log10(rng));
    const int b = histogram_bucket(v);
    ASSERT_GE(v, histogram_bucket_lower(b)) << v;
    ASSERT_LT(v, histogram_bucket_upper(b)) << v;
    if (b > 0 && b < kHistogramBuckets - 1) {
      ASSERT_LE(histogram_bucket_upper(b) / histogram_bucket_lower(b), 1.125 + 1e-12);
    }
  }
  EXPECT_EQ(histogram_bucket(-1.0), 0);
  EXPECT_EQ(histogram_bucket(NAN), 0);
  EXPECT_EQ(histogram_bucket(1e9), kHistogramBuckets - 1);
  for (int b = 1; b + 1 < kHistogramBuckets; ++b) EXPECT_EQ(histogram_bucket_upper(b), histogram_bucket_lower(b + 1));
}

TEST(LatencyHistogram, QuantilesAreWithinOneBucketOfTheExactOnes) {
  std::mt19937_64 rng(2);
  for (int trial = 0; trial < 30; ++trial) {
    std::lognormal_distribution<double> d(std::log(0.01 + 0.002 * trial), 0.3 + 0.05 * trial);
    LatencyHistogram h;
    std::vector<double> v(1 + rng() % 20000);
    for (auto& x : v) h.record(x = d(rng));
    std::sort(v.begin(), v.end());
    const HistogramSnapshot s = h.snapshot();
    ASSERT_EQ(s.count, v.size());
    EXPECT_EQ(s.max, v.back());
    for (double q : {0.5, 0.9, 0.99, 1.0}) {
      const double exact = v[static_cast<size_t>(std::max(1.0, std::ceil(q * double(v.size())))) - 1];
      const double est = s.quantile(q);
      EXPECT_GE(est, exact) << "q " << q;
      EXPECT_LE(est, exact * 1.125 + 1e-12) << "q " << q;
    }
  }
  EXPECT_EQ(HistogramSnapshot{}.quantile(0.5), 0.0);
}

TEST(LatencyHistogram, MergedSnapshotsEqualOneHistogramOfEverything) {
  std::mt19937_64 rng(3);
  std::exponential_distribution<double> d(50.0);
  LatencyHistogram a, b, all;
  for (int i = 0; i < 5000; ++i) {
    const double x = d(rng);
    (i % 3 ? a : b).record(x);
    all.record(x);
  }
  HistogramSnapshot m = a.snapshot();
  m.merge(b.snapshot());
  const HistogramSnapshot s = all.snapshot();
  EXPECT_EQ(m.counts, s.counts);
  EXPECT_EQ(m.count, s.count);
  EXPECT_NEAR(m.sum, s.sum, 1e-9);
  EXPECT_EQ(m.max, s.max);
}

TEST(LatencyHistogram, AReaderBesideTheWriterSeesCountsOnlyGrow) {
  LatencyHistogram h;
  constexpr int kSamples = 2000000;
  std::thread writer([&] {
    for (int i = 0; i < kSamples; ++i) h.record(1e-4 * (1 + i % 100));
  });
  uint64_t last = 0;
  for (int k = 0; k < 2000; ++k) {
    const HistogramSnapshot s = h.snapshot();
    uint64_t sum = 0;
    for (uint64_t c : s.counts) sum += c;
    EXPECT_GE(s.count, last);
    EXPECT_LE(sum, static_cast<uint64_t>(kSamples));
    last = s.count;
  }
  writer.join();
  EXPECT_EQ(h.snapshot().count, static_cast<uint64_t>(kSamples));
}

TEST(LatencyHistogram, PrometheusTextIsCumulativeAndComplete) {
  LatencyHistogram h;
  for (int i = 1; i <= 1000; ++i) h.record(1e-5 * i);  // 10 us .. 10 ms
  const std::string text = prometheus_histograms("segmap_stage_latency_seconds", "Per-stage latency.",
                                                 {{"match", -1, h.snapshot()}, {"describe", 3, h.snapshot()}});
  EXPECT_THAT(text, ::testing::HasSubstr("# TYPE segmap_stage_latency_seconds histogram\n"));
  EXPECT_THAT(text, ::testing::HasSubstr("segmap_stage_latency_seconds_bucket{stage=\"describe\",robot=\"3\",le=\"+Inf\"} 1000\n"));
  EXPECT_THAT(text, ::testing::HasSubstr("segmap_stage_latency_seconds_count{stage=\"match\"} 1000\n"));
  // Cumulative: counts never fall along a series; 2^-10 s = 0.98 ms holds the first 97 samples.
  std::istringstream in(text);
  std::string line;
  uint64_t prev = 0;
  bool saw_ms = false;
  while (std::getline(in, line)) {
    if (line.find("_bucket{stage=\"match\"") == std::string::npos) continue;
    const uint64_t n = std::stoull(line.substr(line.rfind(' ') + 1));
    EXPECT_GE(n, prev) << line;
    prev = n;
    if (line.find("le=\"0.0009765625\"") != std::string::npos) { EXPECT_EQ(n, 97u); saw_ms = true; }
  }
  EXPECT_TRUE(saw_ms);
}

}  // namespace
}  // namespace segmap
