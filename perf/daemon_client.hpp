#pragma once
// What the daemon benchmarks (perf_overload, perf_soak) share about the
// process they watch and the socket they feed: resident memory and open
// descriptors from /proc, a connection to segmapd's UNIX socket, whole writes.
#include <dirent.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <string>
#include <thread>

namespace segmap::perf {

// "self" or a pid, as /proc names them.
inline std::string proc_dir(pid_t pid) { return "/proc/" + (pid > 0 ? std::to_string(pid) : std::string("self")); }

// Resident memory of `pid` (0: this process), MB.
inline double rss_mb(pid_t pid = 0) {
  long pages = 0, resident = 0;
  if (FILE* f = std::fopen((proc_dir(pid) + "/statm").c_str(), "r")) {
    if (std::fscanf(f, "%ld %ld", &pages, &resident) != 2) resident = 0;
    std::fclose(f);
  }
  return static_cast<double>(resident) * static_cast<double>(::sysconf(_SC_PAGESIZE)) / (1 << 20);
}

// Open descriptors of `pid` (0: this process, the listing's own not counted).
inline int open_fds(pid_t pid = 0) {
  int n = 0;
  if (DIR* d = ::opendir((proc_dir(pid) + "/fd").c_str())) {
    while (const dirent* e = ::readdir(d)) n += e->d_name[0] != '.';
    ::closedir(d);
  }
  return pid > 0 ? n : n - 1;
}

// A connection to the socket at `path`, trying `attempts` times 10 ms apart
// (the daemon may still be starting); -1 if none took.
inline int connect_to(const std::string& path, int attempts = 1) {
  sockaddr_un addr{};
  addr.sun_family = AF_UNIX;
  std::memcpy(addr.sun_path, path.c_str(), path.size() + 1);
  for (int attempt = 0; attempt < attempts; ++attempt) {
    if (attempt > 0) std::this_thread::sleep_for(std::chrono::milliseconds(10));
    const int fd = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
    if (fd < 0) continue;
    if (::connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) == 0) return fd;
    ::close(fd);
  }
  return -1;
}

// All of `b` or false (the peer gone).
inline bool write_all(int fd, const std::string& b) {
  for (size_t done = 0; done < b.size();) {
    const ssize_t n = ::send(fd, b.data() + done, b.size() - done, MSG_NOSIGNAL);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) return false;
    done += static_cast<size_t>(n);
  }
  return true;
}

}  // namespace segmap::perf
