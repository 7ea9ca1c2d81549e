#include "core/common/latency_histogram.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace segmap {

int histogram_bucket(double s) {
  if (!(s >= std::ldexp(1.0, kHistogramMinExp))) return 0;  // also NaN and negatives
  if (s >= std::ldexp(1.0, kHistogramMaxExp)) return kHistogramBuckets - 1;
  int e = 0;
  const double m = std::frexp(s, &e);  // s = m * 2^e, m in [0.5, 1)
  const int exp = e - 1;               // s in [2^exp, 2^(exp+1))
  const int sub = std::min(kHistogramSubBuckets - 1, static_cast<int>((2.0 * m - 1.0) * kHistogramSubBuckets));
  return 1 + (exp - kHistogramMinExp) * kHistogramSubBuckets + sub;
}

double histogram_bucket_lower(int b) {
  if (b <= 0) return 0.0;
  if (b >= kHistogramBuckets - 1) return std::ldexp(1.0, kHistogramMaxExp);
  const int exp = (b - 1) / kHistogramSubBuckets + kHistogramMinExp, sub = (b - 1) % kHistogramSubBuckets;
  return std::ldexp(1.0 + double(sub) / kHistogramSubBuckets, exp);
}

double histogram_bucket_upper(int b) {
  if (b >= kHistogramBuckets - 1) return INFINITY;
  return histogram_bucket_lower(b + 1) > 0 ? histogram_bucket_lower(b + 1) : std::ldexp(1.0, kHistogramMinExp);
}

void HistogramSnapshot::merge(const HistogramSnapshot& o) {
  for (int i = 0; i < kHistogramBuckets; ++i) counts[i] += o.counts[i];
  count += o.count;
  sum += o.sum;
  max = std::max(max, o.max);
}

double HistogramSnapshot::quantile(double q) const {
  uint64_t total = 0;
  for (uint64_t c : counts) total += c;
  if (total == 0) return 0.0;
  const double rank = std::max(1.0, std::ceil(q * double(total)));
  uint64_t seen = 0;
  for (int i = 0; i < kHistogramBuckets; ++i) {
    seen += counts[i];
    if (double(seen) >= rank) return std::min(histogram_bucket_upper(i), max);
  }
  return max;
}

uint64_t HistogramSnapshot::count_at_most(double s) const {
  uint64_t n = 0;
  for (int i = 0; i < kHistogramBuckets; ++i)
    if (histogram_bucket_upper(i) <= s) n += counts[i];
  return n;
}

void LatencyHistogram::record(double s) {
  // One writer: load + store is enough, and cheaper than read-modify-write.
  auto bump = [](std::atomic<uint64_t>& a) { a.store(a.load(std::memory_order_relaxed) + 1, std::memory_order_relaxed); };
  bump(counts_[histogram_bucket(s)]);
  bump(count_);
  if (std::isfinite(s)) {
    sum_.store(sum_.load(std::memory_order_relaxed) + s, std::memory_order_relaxed);
    if (s > max_.load(std::memory_order_relaxed)) max_.store(s, std::memory_order_relaxed);
  }
}

HistogramSnapshot LatencyHistogram::snapshot() const {
  HistogramSnapshot h;
  for (int i = 0; i < kHistogramBuckets; ++i) h.counts[i] = counts_[i].load(std::memory_order_relaxed);
  h.count = count_.load(std::memory_order_relaxed);
  h.sum = sum_.load(std::memory_order_relaxed);
  h.max = max_.load(std::memory_order_relaxed);
  return h;
}

std::string prometheus_histograms(const std::string& name, const std::string& help,
                                  const std::vector<LabelledHistogram>& hs) {
  std::string out = "# HELP " + name + " " + help + "\n# TYPE " + name + " histogram\n";
  char buf[64];
  for (const auto& h : hs) {
    std::string labels = "stage=\"" + h.stage + "\"";
    if (h.robot >= 0) labels += ",robot=\"" + std::to_string(h.robot) + "\"";
    for (int e = -17; e <= 3; ++e) {
      std::snprintf(buf, sizeof buf, "%.9g", std::ldexp(1.0, e));
      out += name + "_bucket{" + labels + ",le=\"" + buf + "\"} " + std::to_string(h.data.count_at_most(std::ldexp(1.0, e))) + "\n";
    }
    out += name + "_bucket{" + labels + ",le=\"+Inf\"} " + std::to_string(h.data.count) + "\n";
    std::snprintf(buf, sizeof buf, "%.9g", h.data.sum);
    out += name + "_sum{" + labels + "} " + buf + "\n";
    out += name + "_count{" + labels + "} " + std::to_string(h.data.count) + "\n";
  }
  return out;
}

}  // namespace segmap
