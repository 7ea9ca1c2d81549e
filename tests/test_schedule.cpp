// The time order of several robots' streams (core/pipeline/schedule.hpp),
// which replay and the daemon's localization thread share.
#include <algorithm>
#include <optional>
#include <random>
#include <vector>

#include "core/pipeline/schedule.hpp"
#include "test_support.hpp"

namespace segmap {
namespace {

TEST(Schedule, EarliestRobotIsTheFirstOfTheSmallestTimes) {
  std::mt19937 rng(9);
  for (int trial = 0; trial < 2000; ++trial) {
    const size_t n = rng() % 8;
    std::vector<std::optional<double>> next(n);
    for (auto& t : next)
      if (rng() % 4 != 0) t = double(rng() % 5);  // few values: many ties
    int want = -1;
    for (size_t k = 0; k < n; ++k)
      if (next[k] && (want < 0 || *next[k] < *next[static_cast<size_t>(want)])) want = static_cast<int>(k);
    EXPECT_EQ(earliest_robot(n, [&](size_t k) { return next[k]; }), want);
  }
}

// Taking the earliest item again and again merges the streams into one
// time-ordered stream, each robot's items in their own order.
TEST(Schedule, RepeatedPicksMergeTheStreamsInTimeOrder) {
  std::mt19937 rng(4);
  std::vector<std::vector<double>> streams(5);
  for (auto& s : streams) {
    double t = 0;
    for (int i = 0; i < 50; ++i) s.push_back(t += double(rng() % 3));
  }
  std::vector<size_t> next(streams.size(), 0);
  std::vector<double> merged;
  while (true) {
    const int k = earliest_robot(streams.size(), [&](size_t r) -> std::optional<double> {
      if (next[r] >= streams[r].size()) return std::nullopt;
      return streams[r][next[r]];
    });
    if (k < 0) break;
    merged.push_back(streams[static_cast<size_t>(k)][next[static_cast<size_t>(k)]++]);
  }
  EXPECT_EQ(merged.size(), 250u);
  EXPECT_TRUE(std::is_sorted(merged.begin(), merged.end()));
}

}  // namespace
}  // namespace segmap
