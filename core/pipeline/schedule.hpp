#pragma once
// The time order in which several robots' streams meet localization, shared
// by `segmap replay` (the robots' next scans) and the daemon's localization
// thread (the robots' queued batches): the robot whose next item is earliest,
// ties to the lower index, so that both take the same batches in the same order.
#include <cstddef>
#include <optional>

namespace segmap {

// `next_time(k)`: robot k's next item's time, nullopt when it has none. -1: no robot has one.
template <typename NextTime>
int earliest_robot(size_t robots, NextTime&& next_time) {
  int pick = -1;
  double pick_time = 0.0;
  for (size_t k = 0; k < robots; ++k) {
    const std::optional<double> t = next_time(k);
    if (t && (pick < 0 || *t < pick_time)) {
      pick = static_cast<int>(k);
      pick_time = *t;
    }
  }
  return pick;
}

}  // namespace segmap
