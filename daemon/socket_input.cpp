#include "daemon/socket_input.hpp"

#include <poll.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <memory>

namespace segmap::daemon {

SocketInput::~SocketInput() {
  if (listen_fd_ >= 0) {
    ::close(listen_fd_);
    ::unlink(path_.c_str());
  }
}

Status SocketInput::open() {
  sockaddr_un addr{};
  addr.sun_family = AF_UNIX;
  if (path_.empty() || path_.size() >= sizeof addr.sun_path)
    return Error{"daemon.socket: \"" + path_ + "\" must be 1 to 107 bytes"};
  std::memcpy(addr.sun_path, path_.c_str(), path_.size() + 1);
  struct stat st{};
  if (::lstat(path_.c_str(), &st) == 0) {
    if (!S_ISSOCK(st.st_mode)) return Error{path_ + ": exists and is not a socket; refusing to replace it"};
    ::unlink(path_.c_str());  // left by a daemon that did not shut down cleanly
  }
  listen_fd_ = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC | SOCK_NONBLOCK, 0);
  if (listen_fd_ < 0) return Error{std::string("socket(AF_UNIX): ") + std::strerror(errno)};
  if (::bind(listen_fd_, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0 || ::listen(listen_fd_, 16) != 0) {
    const std::string why = std::strerror(errno);
    ::close(listen_fd_);
    listen_fd_ = -1;
    return Error{path_ + ": cannot listen: " + why};
  }
  // Senders run as other users (the service's umask keeps files private).
  ::chmod(path_.c_str(), 0666);
  return Status::Ok();
}

void SocketInput::run(const std::atomic<bool>& stop, const OnOpen& on_open, const OnFrame& on_frame,
                      const OnClose& on_close, const OnTick& on_tick) {
  struct Connection {
    int fd;
    FrameParser parser;
    FrameStats counted;  // what of parser.stats() is already in the totals
    std::vector<uint16_t> robots;
  };
  std::vector<std::unique_ptr<Connection>> conns;
  std::vector<char> buf(1 << 16);
  std::vector<Frame> frames;
  auto account = [&](Connection& c) {
    const FrameStats& s = c.parser.stats();
    auto add = [](std::atomic<uint64_t>& total, uint64_t now, uint64_t& seen) {
      total.fetch_add(now - seen, std::memory_order_relaxed);
      seen = now;
    };
    add(frames_, s.frames, c.counted.frames);
    add(bad_magic_, s.bad_magic, c.counted.bad_magic);
    add(skipped_bytes_, s.skipped_bytes, c.counted.skipped_bytes);
    add(bad_version_, s.bad_version, c.counted.bad_version);
    add(too_large_, s.too_large, c.counted.too_large);
    add(bad_checksum_, s.bad_checksum, c.counted.bad_checksum);
    add(bad_values_, s.bad_values, c.counted.bad_values);
  };
  std::vector<pollfd> fds;
  while (!stop.load(std::memory_order_relaxed)) {
    fds.assign(1, pollfd{listen_fd_, POLLIN, 0});
    for (const auto& c : conns) fds.push_back({c->fd, POLLIN, 0});
    const int n = ::poll(fds.data(), fds.size(), 50);
    if (on_tick) on_tick();
    if (n <= 0) continue;
    if (fds[0].revents & POLLIN) {
      const int fd = ::accept4(listen_fd_, nullptr, nullptr, SOCK_CLOEXEC | SOCK_NONBLOCK);
      if (fd >= 0) {
        conns.push_back(std::make_unique<Connection>(Connection{fd, FrameParser(max_points_), {}, {}}));
        connections_.fetch_add(1, std::memory_order_relaxed);
      }
    }
    for (size_t i = 1; i < fds.size(); ++i) {
      if (!(fds[i].revents & (POLLIN | POLLHUP | POLLERR))) continue;
      Connection& c = *conns[i - 1];
      bool closed = false;
      // Bounded reads per wake-up so one fast sender cannot starve the others.
      for (int k = 0; k < 64; ++k) {
        const ssize_t got = ::read(c.fd, buf.data(), buf.size());
        if (got > 0) {
          frames.clear();
          c.parser.feed(buf.data(), static_cast<size_t>(got), &frames);
          for (Frame& f : frames) {
            const uint16_t robot = f.robot;
            const bool first = std::find(c.robots.begin(), c.robots.end(), robot) == c.robots.end();
            if (first && on_open) on_open(robot);
            if (on_frame(std::move(f))) {
              if (first) c.robots.push_back(robot);
            } else {
              unknown_robot_.fetch_add(1, std::memory_order_relaxed);
            }
          }
          account(c);
          continue;
        }
        if (got == 0 || (errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR)) closed = true;
        break;
      }
      if (closed) {
        account(c);
        if (c.parser.buffered() > 0) cut_off_.fetch_add(1, std::memory_order_relaxed);
        ::close(c.fd);
        if (on_close) on_close(c.robots);
        c.fd = -1;
      }
    }
    conns.erase(std::remove_if(conns.begin(), conns.end(), [](const auto& c) { return c->fd < 0; }), conns.end());
  }
  for (auto& c : conns) {
    ::close(c->fd);
    if (on_close) on_close(c->robots);
  }
}

SocketStats SocketInput::stats() const {
  SocketStats s;
  auto ld = [](const std::atomic<uint64_t>& a) { return a.load(std::memory_order_relaxed); };
  s.connections = ld(connections_);
  s.unknown_robot = ld(unknown_robot_);
  s.cut_off = ld(cut_off_);
  s.frames.frames = ld(frames_);
  s.frames.bad_magic = ld(bad_magic_);
  s.frames.skipped_bytes = ld(skipped_bytes_);
  s.frames.bad_version = ld(bad_version_);
  s.frames.too_large = ld(too_large_);
  s.frames.bad_checksum = ld(bad_checksum_);
  s.frames.bad_values = ld(bad_values_);
  return s;
}

}  // namespace segmap::daemon
