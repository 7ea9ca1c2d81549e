#pragma once
// Per-stage latency histograms for the 10 Hz budget: log-linear buckets
// (every power of two from 2^-20 s ~ 1 us to 2^7 s split into 8 equal
// parts, so any quantile is known to within 12.5 %), recorded by one thread
// without locks and read by a reporter at any time (relaxed atomics: a
// snapshot may miss the sample being written, never tears a count).
#include <array>
#include <atomic>
#include <cstdint>
#include <string>
#include <vector>

namespace segmap {

inline constexpr int kHistogramMinExp = -20;  // 2^-20 s
inline constexpr int kHistogramMaxExp = 7;    // 2^7 s = 128 s; beyond: the last bucket
inline constexpr int kHistogramSubBuckets = 8;
inline constexpr int kHistogramBuckets = (kHistogramMaxExp - kHistogramMinExp) * kHistogramSubBuckets + 2;  // + under, over

// Bucket of a value in seconds, and a bucket's bounds [lower, upper).
int histogram_bucket(double seconds);
double histogram_bucket_lower(int bucket);
double histogram_bucket_upper(int bucket);

// What a reporter reads: plain counts that merge by addition.
struct HistogramSnapshot {
  std::array<uint64_t, kHistogramBuckets> counts{};
  uint64_t count = 0;
  double sum = 0.0, max = 0.0;
  void merge(const HistogramSnapshot& other);
  // Upper bound of the bucket holding the q-quantile (0 < q <= 1), capped at max; 0 when empty.
  double quantile(double q) const;
  // Samples at most `seconds` (exact when `seconds` is a bucket bound, e.g. a power of two).
  uint64_t count_at_most(double seconds) const;
};

class LatencyHistogram {
 public:
  // One writer thread.
  void record(double seconds);
  // Any thread.
  HistogramSnapshot snapshot() const;

 private:
  std::array<std::atomic<uint64_t>, kHistogramBuckets> counts_{};
  std::atomic<uint64_t> count_{0};
  std::atomic<double> sum_{0.0}, max_{0.0};
};

// One labelled histogram for the text exposition.
struct LabelledHistogram {
  std::string stage;
  int robot = -1;  // -1: no robot label (the localization thread's stages)
  HistogramSnapshot data;
};

// Prometheus text format: `name` as a histogram with `stage` and `robot`
// labels, cumulative buckets at every power of two from 2^-17 s to 2^3 s.
std::string prometheus_histograms(const std::string& name, const std::string& help,
                                  const std::vector<LabelledHistogram>& histograms);

}  // namespace segmap
