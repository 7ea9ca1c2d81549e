#pragma once
// A consumer thread's doorbell. The daemon's queues are lock-free and never
// block their producers; a consumer with nothing to do waits on its Wakeup
// instead of sleeping and polling, and every producer rings it after a push
// (and whoever stops the thread rings it too). A ring while the consumer is
// busy is remembered, so none is lost between its last look at its queues and
// its wait. The wait is bounded so that the consumer keeps beating its
// watchdog heartbeat.
#include <chrono>
#include <condition_variable>
#include <mutex>

namespace segmap::daemon {

class Wakeup {
 public:
  void ring() {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      rung_ = true;
    }
    cv_.notify_one();
  }
  // Returns once rung since the last return, or after `timeout`.
  template <typename Rep, typename Period>
  void wait_for(std::chrono::duration<Rep, Period> timeout) {
    std::unique_lock<std::mutex> lock(mutex_);
    cv_.wait_for(lock, timeout, [&] { return rung_; });
    rung_ = false;
  }

 private:
  std::mutex mutex_;
  std::condition_variable cv_;
  bool rung_ = false;
};

}  // namespace segmap::daemon
