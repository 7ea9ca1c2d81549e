// The daemon's queues between its threads (daemon/drop_queue.hpp) and the
// wakeups its consumers wait on (daemon/wakeup.hpp).
#include <algorithm>
#include <atomic>
#include <chrono>
#include <random>
#include <thread>
#include <vector>

#include "daemon/drop_queue.hpp"
#include "daemon/wakeup.hpp"
#include "test_support.hpp"

namespace segmap {
namespace {

using daemon::DropQueue;
using daemon::Wakeup;
using Policy = DaemonParams::DropPolicy;
using Clock = std::chrono::steady_clock;

TEST(DropQueue, DropOldestHandsTheConsumerTheNewestAndCountsEveryDrop) {
  DropQueue<int> q(4, Policy::kDropOldest);
  for (int i = 0; i < 10; ++i) EXPECT_TRUE(q.push(int(i)));  // the producer never fails below 2x capacity
  std::vector<int> dropped, got;
  int v = 0;
  while (q.peek([&](const int& d) { dropped.push_back(d); })) {
    q.try_pop(&v);
    got.push_back(v);
  }
  EXPECT_EQ(got, (std::vector<int>{6, 7, 8, 9}));
  EXPECT_EQ(dropped, (std::vector<int>{0, 1, 2, 3, 4, 5}));
  EXPECT_EQ(q.dropped(), 6u);
}

TEST(DropQueue, DropNewestRefusesOnceFull) {
  DropQueue<int> q(4, Policy::kDropNewest);
  for (int i = 0; i < 10; ++i) EXPECT_EQ(q.push(int(i)), i < 4);
  std::vector<int> got;
  int v = 0;
  while (q.try_pop(&v)) got.push_back(v);
  EXPECT_EQ(got, (std::vector<int>{0, 1, 2, 3}));
  EXPECT_EQ(q.dropped(), 6u);
}

TEST(DropQueue, ConcurrentProducerAndConsumerLoseNothingUncounted) {
  for (Policy policy : {Policy::kDropOldest, Policy::kDropNewest}) {
    for (uint32_t seed = 1; seed <= 4; ++seed) {
      DropQueue<int> q(8, policy);
      constexpr int kItems = 20000;
      std::atomic<bool> done{false};
      std::vector<int> got;
      std::thread consumer([&] {
        std::mt19937 rng(seed);
        int v = 0;
        while (true) {
          const bool finished = done.load();
          if (q.try_pop(&v)) {
            got.push_back(v);
            if (rng() % 64 == 0) std::this_thread::sleep_for(std::chrono::microseconds(rng() % 200));
          } else if (finished) {
            break;
          }
        }
      });
      std::mt19937 rng(seed * 7);
      for (int i = 0; i < kItems; ++i) {
        q.push(int(i));
        if (rng() % 128 == 0) std::this_thread::sleep_for(std::chrono::microseconds(rng() % 100));
      }
      while (!q.flush()) std::this_thread::yield();
      done = true;
      consumer.join();
      ASSERT_TRUE(std::is_sorted(got.begin(), got.end()));
      EXPECT_EQ(std::adjacent_find(got.begin(), got.end()), got.end()) << "an item arrived twice";
      EXPECT_EQ(got.size() + q.dropped(), static_cast<size_t>(kItems));
      if (policy == Policy::kDropOldest) {
        EXPECT_EQ(got.back(), kItems - 1) << "the newest item must arrive";
      }
    }
  }
}

// A ring before the wait is remembered; a ring wakes a waiter; without one the
// wait ends at its timeout. (Bounds generous: the property is "woken, not
// timed out", not a speed.)
TEST(Wakeup, ARingIsNeverLostAndWakesTheWaiter) {
  Wakeup w;
  w.ring();
  auto t0 = Clock::now();
  w.wait_for(std::chrono::seconds(30));
  EXPECT_LT(Clock::now() - t0, std::chrono::seconds(10)) << "a ring before the wait was lost";
  t0 = Clock::now();
  w.wait_for(std::chrono::milliseconds(50));  // the earlier ring was consumed
  EXPECT_GE(Clock::now() - t0, std::chrono::milliseconds(50));
  for (int round = 0; round < 20; ++round) {
    std::atomic<bool> woken{false};
    std::thread waiter([&] {
      w.wait_for(std::chrono::seconds(30));
      woken = true;
    });
    std::this_thread::sleep_for(std::chrono::milliseconds(round % 3));
    t0 = Clock::now();
    w.ring();
    waiter.join();
    EXPECT_TRUE(woken);
    EXPECT_LT(Clock::now() - t0, std::chrono::seconds(10)) << "round " << round;
  }
}

// push_waiting: a full queue holds the producer until the consumer takes an
// item and rings, and lets it go on stop.
TEST(DropQueue, PushWaitingWaitsForRoomAndStops) {
  DropQueue<int> q(2, Policy::kDropNewest);
  Wakeup room;
  std::atomic<bool> stop{false};
  ASSERT_TRUE(q.push_waiting(1, stop, room));
  ASSERT_TRUE(q.push_waiting(2, stop, room));
  std::thread consumer([&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(30));
    int v = 0;
    q.try_pop(&v);
    room.ring();
  });
  EXPECT_TRUE(q.push_waiting(3, stop, room));
  consumer.join();
  std::vector<int> got;
  int v = 0;
  while (q.try_pop(&v)) got.push_back(v);
  EXPECT_EQ(got, (std::vector<int>{2, 3}));
  ASSERT_TRUE(q.push_waiting(4, stop, room));
  ASSERT_TRUE(q.push_waiting(5, stop, room));
  std::thread stopper([&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(30));
    stop = true;
    room.ring();
  });
  EXPECT_FALSE(q.push_waiting(6, stop, room));
  stopper.join();
  EXPECT_EQ(q.dropped(), 0u);
}

}  // namespace
}  // namespace segmap
