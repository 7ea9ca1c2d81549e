#pragma once
// A bounded single-producer single-consumer queue that never blocks its
// producer (a robot's sensor thread): moodycamel's ReaderWriterQueue,
// preallocated, with the configured policy for a full queue.
//
// drop_newest: the producer refuses a new item while `capacity` are queued.
// drop_oldest: the producer always gets its item in (the ring has room for a
// second `capacity`), and the consumer, before it takes the head, discards the
// oldest items beyond the newest `capacity`: a slow consumer sees the newest
// data, the sensor never waits. If the consumer stalls for another `capacity`
// items, the producer holds the newest item itself (replacing, and dropping,
// the one it held) and hands it over on its next push() or flush().
// Dropped items go to the consumer's `on_drop` (the localization thread keeps
// a dropped batch's merges and retirements) or vanish on the producer side.
#include <atomic>
#include <chrono>
#include <cstdint>
#include <optional>

#include <readerwriterqueue/readerwriterqueue.h>

#include "core/config/config.hpp"
#include "daemon/wakeup.hpp"

namespace segmap::daemon {

template <typename T>
class DropQueue {
 public:
  using Policy = DaemonParams::DropPolicy;
  DropQueue(size_t capacity, Policy policy) : capacity_(capacity), policy_(policy), q_(2 * capacity) {}

  // Producer. False when the item (or, drop_oldest, a later consumer-side
  // discard) was dropped; never blocks, never allocates.
  bool push(T&& item) {
    if (policy_ == Policy::kDropNewest) {
      if (q_.size_approx() >= capacity_ || !q_.try_enqueue(std::move(item))) {
        dropped_.fetch_add(1, std::memory_order_relaxed);
        return false;
      }
      return true;
    }
    if (flush() && q_.try_enqueue(std::move(item))) return true;  // try_enqueue leaves `item` alone when full
    const bool replaced = pending_.has_value();
    if (replaced) dropped_.fetch_add(1, std::memory_order_relaxed);
    pending_.emplace(std::move(item));
    return !replaced;
  }
  // Producer: hands over the item push() had to hold; true when none is held.
  bool flush() {
    if (pending_ && q_.try_enqueue(std::move(*pending_))) pending_.reset();
    return !pending_;
  }
  // Producer of recorded data replayed as fast as possible: waits for room
  // instead of dropping (there is no sensor to fall behind), on `room`, which
  // the consumer rings after it takes an item. False if `stop`.
  bool push_waiting(T&& item, const std::atomic<bool>& stop, Wakeup& room) {
    while (q_.size_approx() >= capacity_) {
      if (stop.load(std::memory_order_relaxed)) return false;
      room.wait_for(std::chrono::milliseconds(20));
    }
    return q_.try_enqueue(std::move(item));
  }

  // Consumer: the head after the policy's discards (null when empty); valid
  // until pop().
  template <typename OnDrop>
  T* peek(OnDrop&& on_drop) {
    if (policy_ == Policy::kDropOldest) {
      while (q_.size_approx() > capacity_) {
        T old;
        if (!q_.try_dequeue(old)) break;
        dropped_.fetch_add(1, std::memory_order_relaxed);
        on_drop(old);
      }
    }
    return q_.peek();
  }
  T* peek() {
    return peek([](const T&) {});
  }
  bool pop() { return q_.pop(); }
  bool try_pop(T* out) {
    if (!peek()) return false;
    return q_.try_dequeue(*out);
  }

  size_t size() const { return q_.size_approx(); }
  size_t capacity() const { return capacity_; }
  uint64_t dropped() const { return dropped_.load(std::memory_order_relaxed); }

 private:
  size_t capacity_;
  Policy policy_;
  moodycamel::ReaderWriterQueue<T> q_;
  std::optional<T> pending_;  // producer only
  std::atomic<uint64_t> dropped_{0};
};

}  // namespace segmap::daemon
