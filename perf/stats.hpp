#pragma once
// Order statistics of a benchmark's samples (ms per scan, per stage).
#include <algorithm>
#include <vector>

namespace segmap::perf {

// The q-quantile of v by nearest rank (0 for none).
inline double quantile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const size_t i = std::min(v.size() - 1, static_cast<size_t>(q * static_cast<double>(v.size() - 1) + 0.5));
  return v[i];
}

}  // namespace segmap::perf
