#pragma once
// The live input: a UNIX stream socket that any number of senders connect to
// (`segmap send`, or a robot's driver), each streaming frames (frame.hpp).
// One thread polls the listening socket and every connection, so each robot's
// queue has this thread as its single producer.
#include <atomic>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "core/common/result.hpp"
#include "daemon/frame.hpp"

namespace segmap::daemon {

struct SocketStats {
  uint64_t connections = 0;
  FrameStats frames;              // summed over connections, closed ones included
  uint64_t unknown_robot = 0;     // valid frames for a robot id that is not a live robot
  uint64_t cut_off = 0;           // connections closed in the middle of a frame (its bytes dropped)
};

class SocketInput {
 public:
  // A frame for a robot: return false if the robot id is unknown (counted).
  using OnFrame = std::function<bool(Frame&& frame)>;
  // A connection closed; `robots` are the ids it sent frames for.
  using OnClose = std::function<void(const std::vector<uint16_t>& robots)>;
  using OnOpen = std::function<void(uint16_t robot)>;  // first frame of a robot on a connection
  using OnTick = std::function<void()>;                // every poll round (at least every 50 ms)

  SocketInput(std::string path, uint32_t max_points) : path_(std::move(path)), max_points_(max_points) {}
  ~SocketInput();
  // Binds and listens (a stale socket file from a crash is replaced; any
  // other file at the path is an error).
  Status open();
  // Serves until `stop`; polls every 50 ms for it.
  void run(const std::atomic<bool>& stop, const OnOpen& on_open, const OnFrame& on_frame, const OnClose& on_close,
           const OnTick& on_tick = nullptr);

  // Any thread: counts so far (relaxed; a reporter's view).
  SocketStats stats() const;
  const std::string& path() const { return path_; }

 private:
  std::string path_;
  uint32_t max_points_;
  int listen_fd_ = -1;
  // Written by run()'s thread only.
  std::atomic<uint64_t> connections_{0}, unknown_robot_{0}, cut_off_{0};
  std::atomic<uint64_t> frames_{0}, bad_magic_{0}, skipped_bytes_{0}, bad_version_{0}, too_large_{0},
      bad_checksum_{0}, bad_values_{0};
};

}  // namespace segmap::daemon
