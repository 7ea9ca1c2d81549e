#pragma once
// Adds the milliseconds its scope lasted to a stage's total: the per-stage
// times of the front end and of localization, read by the latency histograms.
#include <chrono>

namespace segmap {

class StageTimer {
 public:
  explicit StageTimer(double* total_ms) : total_ms_(total_ms), start_(std::chrono::steady_clock::now()) {}
  ~StageTimer() {
    *total_ms_ += std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start_).count();
  }
  StageTimer(const StageTimer&) = delete;
  StageTimer& operator=(const StageTimer&) = delete;

 private:
  double* total_ms_;
  std::chrono::steady_clock::time_point start_;
};

}  // namespace segmap
