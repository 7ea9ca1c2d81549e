// The socket frame parser fuzzed through the real socket: segmapd (the
// service's binary) live on its UNIX socket, fed by a client that sends, for
// --inputs inputs or --seconds,
//   - the inputs of a libFuzzer corpus of the frame parser (tests/fuzz_smoke.sh
//     --corpus DIR keeps one: DIR/frame), and
//   - mutations of them and of frames it makes (bit flips, bytes and words
//     set to edge values, ranges inserted, erased, repeated, spliced,
//     truncations), half of them sealed again with a valid CRC so that what
//     they carry (odd times, non-rigid or non-finite poses, empty, huge or
//     non-finite points, other robots) gets past the checksum to the parser's
//     checks and, where it passes them, to a robot's front end,
// in writes of random sizes on connections of 1-8 inputs, while a second
// client sends a canary robot's good scans at 5 Hz.
// What the daemon counts must equal what an independent parser (the same
// FrameParser, fed each connection's bytes in one piece here) counts: frames
// accepted, refusals by reason, frames for unknown robots, connections cut
// off; each robot's accepted frames are all accounted for (scans, dropped or
// stale); the daemon stays up, exits 0, and holds its descriptors and memory.
//   perf_fuzz_socket [--corpus DIR] [--inputs N] [--seconds T] [--seed S] [--segmapd PATH] [--json F]
// Exit 1 when any of that fails.
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

#include "core/common/command_line.hpp"
#include "core/common/files.hpp"
#include "daemon/frame.hpp"
#include "perf/daemon_client.hpp"
#include "perf/process.hpp"
#include "segmap/format/envelope.hpp"
#include "segmap/kernels/cpu_features.hpp"

namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;
using namespace segmap;

double since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

constexpr uint16_t kFuzzRobot = 0, kCanaryRobot = 1;
constexpr uint32_t kMaxPoints = 100000;  // the config's max_points_per_frame, and the local parser's

// Frames whose fields the parser must check: odd times, poses that are not
// rigid or not finite, no points, points far away or not finite, other robots.
std::string make_frame(std::mt19937_64& rng, double* clock) {
  std::uniform_real_distribution<double> u(0, 1);
  daemon::Frame f;
  const double r = u(rng);
  f.robot = r < 0.7 ? kFuzzRobot : static_cast<uint16_t>(2 + rng() % 60000);
  *clock += 0.1;
  f.time = *clock;
  const double odd = u(rng);
  if (odd < 0.05) f.time = std::numeric_limits<double>::quiet_NaN();
  else if (odd < 0.1) f.time = -1e300;
  else if (odd < 0.15) f.time = *clock - 50;  // back in time
  f.pose.translation() = Eigen::Vector3d(*clock, 0, 0);
  const double bad_pose = u(rng);
  if (bad_pose < 0.05) f.pose.matrix()(0, 0) = 2;  // not a rotation
  else if (bad_pose < 0.1) f.pose.matrix()(1, 3) = std::numeric_limits<double>::infinity();
  else if (bad_pose < 0.15) f.pose.translation() = Eigen::Vector3d(1e12, -1e12, 1e9);
  const size_t n = u(rng) < 0.1 ? 0 : rng() % 3000;
  std::uniform_real_distribution<float> c(-40, 40);
  for (size_t i = 0; i < n; ++i) f.points.push_back(c(rng), c(rng), 0.05f * c(rng), 0.5f);
  const double bad_points = u(rng);
  if (n > 0 && bad_points < 0.1) f.points.x[rng() % n] = std::numeric_limits<float>::quiet_NaN();
  else if (n > 0 && bad_points < 0.2) f.points.z[rng() % n] = 3e38f;
  else if (bad_points < 0.3)
    for (size_t i = 0; i < n; ++i) f.points.x[i] = 0, f.points.y[i] = 0, f.points.z[i] = 0;  // one place
  return daemon::encode_frame(f, u(rng) < 0.8);
}

// Puts a valid CRC at the end, as a frame of these bytes would carry.
void reseal(std::string* b) {
  if (b->size() < daemon::kFrameHeaderBytes + 4) return;
  const uint32_t crc = format::crc32(b->data(), b->size() - 4);
  std::memcpy(b->data() + b->size() - 4, &crc, 4);
}

void mutate(std::string* b, const std::vector<std::string>& pool, std::mt19937_64& rng) {
  static const uint32_t edges[] = {0u, 1u, 2u, 0x7fffffffu, 0xffffffffu, kMaxPoints, kMaxPoints + 1, 0x80000000u, 3u};
  const int ops = 1 + static_cast<int>(rng() % 8);
  for (int k = 0; k < ops; ++k) {
    const size_t n = b->size();
    switch (rng() % 8) {
      case 0: if (n) (*b)[rng() % n] ^= static_cast<char>(1u << (rng() % 8)); break;
      case 1: if (n) (*b)[rng() % n] = static_cast<char>(rng()); break;
      case 2:
        if (n >= 4) {
          // Header words most often: the version, robot, count and flags.
          const size_t at = rng() % 2 ? std::min(n - 4, std::vector<size_t>{4, 6, 112, 116}[rng() % 4]) : rng() % (n - 3);
          const uint32_t v = edges[rng() % std::size(edges)];
          std::memcpy(b->data() + at, &v, std::min<size_t>(4, n - at));
        }
        break;
      case 3: b->insert(n ? rng() % n : 0, std::string(1 + rng() % 64, static_cast<char>(rng()))); break;
      case 4: if (n > 1) { const size_t at = rng() % n; b->erase(at, 1 + rng() % std::min<size_t>(n - at, 256)); } break;
      case 5: if (n > 1) { const size_t at = rng() % n; b->insert(at, b->substr(at, 1 + rng() % 512)); } break;
      case 6:
        if (!pool.empty()) {
          const std::string& o = pool[rng() % pool.size()];
          const size_t cut = n ? rng() % n : 0, from = o.empty() ? 0 : rng() % o.size();
          *b = b->substr(0, cut) + o.substr(from);
        }
        break;
      case 7: if (n > 1) b->resize(rng() % n); break;
    }
  }
}

// One connection's bytes as the daemon's parser would see them, and what the
// daemon is then expected to count.
struct Expected {
  daemon::FrameStats frames;
  uint64_t unknown_robot = 0, cut_off = 0, connections = 0;
  std::map<uint16_t, uint64_t> per_robot;
  void add(const std::string& bytes) {
    daemon::FrameParser p(kMaxPoints);
    std::vector<daemon::Frame> out;
    p.feed(bytes.data(), bytes.size(), &out);
    const daemon::FrameStats& s = p.stats();
    frames.frames += s.frames, frames.bad_magic += s.bad_magic, frames.bad_version += s.bad_version;
    frames.too_large += s.too_large, frames.bad_checksum += s.bad_checksum, frames.bad_values += s.bad_values;
    for (const auto& f : out) {
      if (f.robot == kFuzzRobot || f.robot == kCanaryRobot) ++per_robot[f.robot];
      else ++unknown_robot;
    }
    cut_off += p.buffered() > 0;
    ++connections;
  }
};

// Writes `b` in pieces of random sizes, now and then pausing so that the
// daemon reads a frame in parts.
bool send_in_pieces(int fd, const std::string& b, std::mt19937_64& rng) {
  for (size_t done = 0; done < b.size();) {
    const size_t piece = std::min(b.size() - done, rng() % 4 == 0 ? 1 + rng() % 16 : 1 + rng() % 65536);
    if (!perf::write_all(fd, b.substr(done, piece))) return false;
    done += piece;
    if (rng() % 64 == 0) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  return true;
}

void canary(const std::string& sock, const std::atomic<bool>* stop, std::atomic<uint64_t>* sent, std::string* bytes) {
  const int fd = perf::connect_to(sock, 100);
  if (fd < 0) return;
  std::mt19937_64 rng(99);
  std::uniform_real_distribution<float> u(-1, 1);
  for (uint64_t i = 0; !stop->load(); ++i) {
    daemon::Frame f;
    f.robot = kCanaryRobot;
    f.time = 0.2 * static_cast<double>(i);
    f.pose.translation() = Eigen::Vector3d(0.2 * static_cast<double>(i), 0, 0);
    // Two walls along the way and a box: something to segment.
    for (int k = 0; k < 1500; ++k) {
      const float x = 20 * u(rng), z = 1.5f + 1.5f * u(rng);
      f.points.push_back(x, k % 2 ? 6.f : -6.f, z, 0.3f);
    }
    for (int k = 0; k < 500; ++k) f.points.push_back(8 + u(rng), 2 + u(rng), 0.5f + 0.5f * u(rng), 0.6f);
    const std::string b = daemon::encode_frame(f);
    if (!perf::write_all(fd, b)) break;
    *bytes += b;
    sent->fetch_add(1);
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
  }
  ::close(fd);
}

}  // namespace

int main(int argc, char** argv) {
  std::string corpus_dir, segmapd, json_out;
  uint64_t inputs = 100000, seed = 1;
  double seconds = 120;
  CLI::App app("The socket frame parser fuzzed through a running segmapd's socket.", "perf_fuzz_socket");
  app.add_option("--corpus", corpus_dir, "a libFuzzer corpus of fuzz_frame (its inputs: a piece size byte, then bytes)");
  app.add_option("--inputs", inputs, "inputs to send (default 100000)")
      ->check(command_line::value_check(command_line::Kind::kInteger, 1, 1e12));
  app.add_option("--seconds", seconds, "at most this long (default 120)")
      ->check(command_line::value_check(command_line::Kind::kNumber, 1, 1e7));
  app.add_option("--seed", seed, "the mutations' draws (default 1)");
  app.add_option("--segmapd", segmapd, "the daemon (default ../daemon/segmapd beside this program)");
  app.add_option("--json", json_out, "write the results here");
  if (auto exit_code = command_line::parse(app, argc, argv, "perf_fuzz_socket")) return *exit_code;
  if (segmapd.empty()) segmapd = (fs::canonical("/proc/self/exe").parent_path().parent_path() / "daemon" / "segmapd").string();

  std::vector<std::string> pool;
  if (!corpus_dir.empty()) {
    std::error_code ec;
    for (const auto& e : fs::directory_iterator(corpus_dir, ec)) {
      auto bytes = read_file(e.path().string());
      if (bytes && bytes->size() > 1) pool.push_back(bytes->substr(1));  // fuzz_frame's first byte is its piece size
    }
    if (ec) { std::fprintf(stderr, "perf_fuzz_socket: %s: %s\n", corpus_dir.c_str(), ec.message().c_str()); return 2; }
    std::sort(pool.begin(), pool.end());  // directory order is not the same everywhere
  }
  const size_t corpus_inputs = pool.size();

  char templ[] = "/tmp/segmap_fuzz_socket_XXXXXX";
  if (!::mkdtemp(templ)) { std::perror("perf_fuzz_socket: mkdtemp"); return 1; }
  const std::string work = templ, state = work + "/state", sock = work + "/segmapd.sock", config = work + "/fuzz.toml";
  {
    std::ofstream c(config);
    c << "[description]\ndescriptor = \"cnn\"\nmodel = \"" SEGMAP_SOURCE_DIR "/models/segmap64.segmapnn\"\nint8 = true\n"
      << "turns = 1\n[daemon]\nstate_dir = \"" << state << "\"\nsocket = \"" << sock
      << "\"\nmax_points_per_frame = " << kMaxPoints << "\nsnapshot_interval_s = 30\n"
      << "[[robot]]\nname = \"fuzzed\"\n[[robot]]\nname = \"canary\"\n";
  }
  const std::string log = work + "/segmapd.log";
  const pid_t pid = perf::spawn({segmapd, "--config", config}, log);
  if (pid < 0) { std::fprintf(stderr, "perf_fuzz_socket: cannot start %s\n", segmapd.c_str()); return 1; }
  const int probe = perf::connect_to(sock, 3000);  // up to 30 s for the model to load
  if (probe < 0) { std::fprintf(stderr, "perf_fuzz_socket: segmapd never opened %s (log %s)\n", sock.c_str(), log.c_str()); return 1; }
  ::close(probe);

  Expected expected;
  expected.add("");  // the probe: a connection, nothing sent
  std::atomic<bool> stop_canary{false};
  std::atomic<uint64_t> canaries{0};
  std::string canary_bytes;
  std::thread canary_thread(canary, sock, &stop_canary, &canaries, &canary_bytes);

  std::mt19937_64 rng(seed);
  std::map<std::string, uint64_t> kinds;
  uint64_t sent = 0, bytes_sent = 0, resealed = 0, failed_writes = 0;
  double clock = 0, rss_start = 0, rss_max = 0;
  int fds_start = -1, fds_max = 0;
  const auto t0 = Clock::now();
  double next_sample = 0;
  bool died = false;
  while (sent < inputs && since(t0) < seconds) {
    const int fd = perf::connect_to(sock, 10);
    if (fd < 0) { died = true; break; }
    std::string connection;
    const int n = 1 + static_cast<int>(rng() % 8);
    for (int i = 0; i < n && sent < inputs; ++i, ++sent) {
      std::string b;
      const uint64_t pick = rng() % 8;
      if (pick < 2 && !pool.empty()) { b = pool[rng() % pool.size()]; ++kinds["corpus"]; }
      else if (pick < 5 && !pool.empty()) { b = pool[rng() % pool.size()]; mutate(&b, pool, rng); ++kinds["corpus_mutated"]; }
      else if (pick < 7) { b = make_frame(rng, &clock); mutate(&b, pool, rng); ++kinds["frame_mutated"]; }
      else { b = make_frame(rng, &clock); ++kinds["frame_odd_values"]; }
      if (pick >= 2 && pick < 7 && rng() % 2) { reseal(&b); ++resealed; }
      if (!send_in_pieces(fd, b, rng)) { ++failed_writes; break; }
      connection += b;
      bytes_sent += b.size();
    }
    ::close(fd);
    expected.add(connection);
    if (since(t0) >= next_sample) {
      if (::waitpid(pid, nullptr, WNOHANG) == pid) { died = true; break; }
      const double rss = perf::rss_mb(pid);
      const int fds = perf::open_fds(pid);
      if (fds_start < 0) fds_start = fds, rss_start = rss;
      rss_max = std::max(rss_max, rss);
      fds_max = std::max(fds_max, fds);
      std::printf("t %5.0f s: %llu inputs, RSS %.0f MB, %d descriptors\n", since(t0), static_cast<unsigned long long>(sent), rss, fds);
      std::fflush(stdout);
      next_sample += 5;
    }
  }
  stop_canary = true;
  canary_thread.join();
  expected.add(canary_bytes);
  const double wall = since(t0);
  std::this_thread::sleep_for(std::chrono::seconds(2));  // the daemon reads what is in flight
  const int fds_end = died ? -1 : perf::open_fds(pid);
  const double rss_end = died ? 0 : perf::rss_mb(pid);
  if (!died) ::kill(pid, SIGTERM);
  const int exit_code = perf::wait_exit(pid);

  nlohmann::json report;
  if (auto text = read_file(state + "/latency.json"); text) report = nlohmann::json::parse(*text, nullptr, false);
  const nlohmann::json& f = report.is_object() && report.contains("frames") ? report["frames"] : nlohmann::json::object();
  auto got = [&](const char* key) { return f.value(key, uint64_t{0}); };
  auto refused = [&](const char* key) { return f.contains("refused") ? f["refused"].value(key, uint64_t{0}) : uint64_t{0}; };
  std::vector<std::string> mismatches;
  auto check = [&](const std::string& what, uint64_t want, uint64_t have) {
    if (want != have) mismatches.push_back(what + ": expected " + std::to_string(want) + ", the daemon counted " + std::to_string(have));
  };
  check("accepted", expected.frames.frames, got("accepted"));
  check("bad_magic", expected.frames.bad_magic, refused("bad_magic"));
  check("bad_version", expected.frames.bad_version, refused("bad_version"));
  check("too_large", expected.frames.too_large, refused("too_large"));
  check("bad_checksum", expected.frames.bad_checksum, refused("bad_checksum"));
  check("bad_values", expected.frames.bad_values, refused("bad_values"));
  check("cut_off", expected.cut_off, refused("cut_off"));
  check("unknown_robot", expected.unknown_robot, got("unknown_robot"));
  check("connections", expected.connections, got("connections"));
  // Every accepted frame of a robot is a scan, or counted as dropped or stale.
  nlohmann::json robots = nlohmann::json::array();
  if (report.is_object() && report.contains("robots")) {
    for (size_t k = 0; k < report["robots"].size(); ++k) {
      const auto& r = report["robots"][k];
      const uint64_t accounted = r.value("scans", uint64_t{0}) + r.value("input_dropped", uint64_t{0}) + r.value("stale_frames", uint64_t{0});
      check(r.value("name", std::string("?")) + " frames accounted", expected.per_robot[static_cast<uint16_t>(k)], accounted);
      robots.push_back({{"name", r.value("name", std::string())}, {"accepted", expected.per_robot[static_cast<uint16_t>(k)]},
                        {"scans", r.value("scans", uint64_t{0})}, {"dropped", r.value("input_dropped", uint64_t{0})},
                        {"stale", r.value("stale_frames", uint64_t{0})}});
    }
  } else {
    mismatches.push_back("no report at " + state + "/latency.json");
  }
  const bool fds_held = !died && fds_end >= 0 && fds_end <= fds_start + 2;
  const bool ok = !died && exit_code == 0 && mismatches.empty() && fds_held && canaries.load() > 0;

  nlohmann::ordered_json j;
  j["cpu"] = kernels::detect_cpu_features().brand;
  j["seed"] = seed;
  j["inputs"] = sent;
  j["corpus_inputs"] = corpus_inputs;
  j["by_kind"] = kinds;
  j["resealed"] = resealed;
  j["bytes"] = bytes_sent;
  j["connections"] = expected.connections;
  j["wall_s"] = wall;
  j["inputs_per_s"] = static_cast<double>(sent) / wall;
  j["canary_frames"] = canaries.load();
  j["expected"] = {{"accepted", expected.frames.frames}, {"bad_magic", expected.frames.bad_magic},
                   {"bad_version", expected.frames.bad_version}, {"too_large", expected.frames.too_large},
                   {"bad_checksum", expected.frames.bad_checksum}, {"bad_values", expected.frames.bad_values},
                   {"cut_off", expected.cut_off}, {"unknown_robot", expected.unknown_robot}};
  j["daemon_frames"] = f;
  j["robots"] = robots;
  j["mismatches"] = mismatches;
  j["daemon_died"] = died;
  j["daemon_exit"] = exit_code;
  j["failed_writes"] = failed_writes;
  j["rss_mb"] = {{"start", rss_start}, {"max", rss_max}, {"end", rss_end}};
  j["fds"] = {{"start", fds_start}, {"max", fds_max}, {"end", fds_end}};
  j["ok"] = ok;
  std::printf("perf_fuzz_socket: %llu inputs (%llu resealed) on %llu connections in %.0f s; accepted %llu, refused %llu, "
              "unknown robot %llu, cut off %llu; %zu mismatches; canary %llu frames; RSS %.0f -> %.0f MB; descriptors %d -> %d; "
              "exit %d: %s\n",
              static_cast<unsigned long long>(sent), static_cast<unsigned long long>(resealed),
              static_cast<unsigned long long>(expected.connections), wall,
              static_cast<unsigned long long>(expected.frames.frames), static_cast<unsigned long long>(expected.frames.rejected()),
              static_cast<unsigned long long>(expected.unknown_robot), static_cast<unsigned long long>(expected.cut_off),
              mismatches.size(), static_cast<unsigned long long>(canaries.load()), rss_start, rss_end, fds_start, fds_end,
              exit_code, ok ? "ok" : "FAILED");
  for (const auto& m : mismatches) std::printf("  %s\n", m.c_str());
  if (died) std::printf("  segmapd died (log %s)\n", log.c_str());
  if (!json_out.empty()) {
    auto s = write_file_atomically(json_out, j.dump(1) + "\n");
    if (!s) { std::fprintf(stderr, "perf_fuzz_socket: %s\n", s.error().c_str()); return 1; }
  }
  if (ok) {
    std::error_code ec;
    fs::remove_all(work, ec);
  }
  return ok ? 0 : 1;
}
