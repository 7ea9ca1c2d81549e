// segmap send: stream a recorded sequence into a running segmapd over its
// UNIX socket, frame by frame (daemon/frame.hpp), at a fixed rate.
#include <poll.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <cerrno>
#include <charconv>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <thread>

#include "core/common/allocator.hpp"
#include "core/io/recording.hpp"
#include "daemon/frame.hpp"
#include "tools/segmap/cli.hpp"

namespace segmap::cli {
namespace {

bool write_all(int fd, const std::string& bytes) {
  size_t done = 0;
  while (done < bytes.size()) {
    const ssize_t n = ::send(fd, bytes.data() + done, bytes.size() - done, MSG_NOSIGNAL);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) return false;
    done += static_cast<size_t>(n);
  }
  return true;
}

int run_send(const std::vector<std::string>& positional, const std::map<std::string, std::string>& opt) {
  keep_freed_memory_for_reuse();  // a frame a scan, megabytes each
  if (positional.size() != 1) return usage_error("send", "expects exactly one ROBOT (a folder or FILE.mcap[#/NS])");
  if (!opt.count("--socket")) return usage_error("send", "--socket is required");
  if (!opt.count("--robot")) return usage_error("send", "--robot is required (the daemon's [[robot]] index)");
  const unsigned robot = value(opt, "--robot", 0u);
  const double rate = value(opt, "--rate", 10.0);
  const unsigned passes = value(opt, "--loop", 1u);
  const unsigned first_pass = value(opt, "--first-pass", 0u);
  if (first_pass >= passes) return usage_error("send", "--first-pass must be below --loop");
  auto seq = io::open_recording(positional[0], recording_topics(opt));
  if (!seq) { std::fprintf(stderr, "segmap send: %s\n", seq.error().c_str()); return 1; }
  for (const auto& note : seq->notes) std::fprintf(stderr, "segmap send: %s: %s\n", positional[0].c_str(), note.c_str());

  const std::string& path = opt.at("--socket");
  sockaddr_un addr{};
  addr.sun_family = AF_UNIX;
  if (path.size() >= sizeof addr.sun_path) return usage_error("send", "--socket path too long");
  std::memcpy(addr.sun_path, path.c_str(), path.size() + 1);
  const int fd = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
  // The daemon may still be starting: retry for a few seconds.
  bool connected = false;
  for (int attempt = 0; attempt < 100 && fd >= 0 && !connected; ++attempt) {
    connected = ::connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) == 0;
    if (!connected) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  if (!connected) {
    std::fprintf(stderr, "segmap send: %s: cannot connect: %s\n", path.c_str(), std::strerror(errno));
    return 1;
  }
  using clock = std::chrono::steady_clock;
  const auto start = clock::now();
  size_t sent = 0, skipped = 0;
  // Each further pass goes on in time (its stamps after the last pass's, one
  // recorded period apart) with the recorded poses: the robot drives its
  // stretch again from where it first started.
  const double period = seq->size() > 1 ? (seq->times.back() - seq->times.front()) / double(seq->size() - 1) : 0.1;
  const double pass_s = seq->size() ? seq->times.back() - seq->times.front() + period : 0.0;
  const size_t k0 = first_pass * seq->size();
  for (size_t k = k0; k < passes * seq->size(); ++k) {
    const size_t i = k % seq->size(), pass = k / seq->size();
    auto scan = io::read_scan(*seq, i);
    if (!scan) {
      std::fprintf(stderr, "segmap send: %s (skipped)\n", scan.error().c_str());
      ++skipped;
      continue;
    }
    daemon::Frame f;
    f.robot = static_cast<uint16_t>(robot);
    f.time = seq->times[i] + static_cast<double>(pass) * pass_s;
    if (seq->has_recorded_poses()) f.pose = seq->recorded_pose(i);
    f.points = std::move(*scan);
    if (rate > 0) std::this_thread::sleep_until(start + std::chrono::duration<double>(static_cast<double>(k - k0) / rate));
    if (!write_all(fd, daemon::encode_frame(f))) {
      std::fprintf(stderr, "segmap send: %s: the daemon closed the connection after %zu frames\n", path.c_str(), sent);
      ::close(fd);
      return 1;
    }
    ++sent;
  }
  ::shutdown(fd, SHUT_WR);
  // Wait for the daemon to take everything (it closes when we do).
  char c;
  while (::read(fd, &c, 1) > 0) {}
  ::close(fd);
  std::printf("sent %zu frames of %s as robot %u (%zu unreadable scans skipped)\n", sent, positional[0].c_str(), robot, skipped);
  return skipped == 0 ? 0 : 1;
}

}  // namespace

const Command& send_command() {
  static const Command cmd{
      "send",
      "send ROBOT --socket PATH --robot N [--rate HZ] [--loop PASSES [--first-pass K]]",
      "Stream a recorded robot into a running segmapd as live robot N ([[robot]] index without a dir),\n"
      "one framed scan per period. ROBOT: a KITTI-layout folder (velodyne/*.bin, times.txt, odometry.txt or\n"
      "poses.txt) or a ROS 2 MCAP recording, FILE.mcap or FILE.mcap#/NS (see segmap replay --help).",
      with_recording_topics({{"--socket", true, "the daemon's socket (daemon.socket)"},
       {"--robot", true, "robot id: the index of a live [[robot]] in the daemon's config", Kind::kInteger, 0, 65535},
       {"--rate", true, "frames per second (default 10; 0: as fast as the socket takes them)", Kind::kNumber, 0},
       {"--loop", true, "send the recording this many times, each pass's stamps after the last's (default 1)",
        Kind::kInteger, 1},
       {"--first-pass", true, "start at this pass of --loop (a sender restarted mid-run; default 0)", Kind::kInteger, 0}}),
      run_send};
  return cmd;
}

}  // namespace segmap::cli
