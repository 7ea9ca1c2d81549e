// Crash trials: segmapd killed with SIGKILL at random moments while it
// replays robots and writes map snapshots (and, in a third of the trials, the
// PLY export SIGUSR1 asked for up to 1.5 s before), then checked and started again on the
// same state directory. Per trial: what a restart loads (`--check-state`),
// whether anything newer was lost or damaged, and how much of the run's map
// the loaded snapshot misses in time; as JSON.
//   perf_crash --world DIR [--segmapd PATH] [--trials N] [--snapshot-interval S] [--max-run S] [--seed N]
//              [--json out.json]
// DIR: a `segmap sim` output (robot_K folders), replayed at the recorded rate.
#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "core/common/command_line.hpp"
#include "core/common/files.hpp"
#include "core/common/json.hpp"
#include "core/io/ply.hpp"
#include "perf/process.hpp"
#include "perf/stats.hpp"
#include "segmap/kernels/cpu_features.hpp"

namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::system_clock;  // compared with the files' modification times

double seconds_since_epoch(Clock::time_point t) { return std::chrono::duration<double>(t.time_since_epoch()).count(); }

double mtime_s(const std::string& path) {
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0) return 0;
  return static_cast<double>(st.st_mtim.tv_sec) + 1e-9 * static_cast<double>(st.st_mtim.tv_nsec);
}

using segmap::perf::spawn;
using segmap::perf::wait_exit;

struct Check {
  int exit_code = -1;
  std::string loaded;  // the snapshot's path, empty if none
  size_t segments = 0;
  size_t rejected = 0;
  bool foreign = false;
};

Check check_state(const std::string& segmapd, const std::string& config, const std::string& out) {
  Check c;
  std::error_code ec;
  fs::remove(out, ec);
  const pid_t pid = spawn({segmapd, "--config", config, "--check-state"}, out);
  if (pid < 0) return c;
  c.exit_code = wait_exit(pid);
  std::ifstream in(out);
  for (std::string line; std::getline(in, line);) {
    if (line.rfind("rejected: ", 0) == 0) ++c.rejected;
    if (line.rfind("foreign: ", 0) == 0) c.foreign = true;
    if (line.rfind("loaded: ", 0) == 0) {
      const size_t open = line.find(" (");
      c.loaded = line.substr(8, open == std::string::npos ? std::string::npos : open - 8);
      if (open != std::string::npos) c.segments = std::strtoul(line.c_str() + open + 2, nullptr, 10);
    }
  }
  return c;
}

// The newest snapshot file by its sequence number (snapshot-<seq>.segmap).
std::string newest_snapshot(const std::string& dir, size_t* files) {
  std::string best;
  uint64_t best_seq = 0;
  *files = 0;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(dir, ec)) {
    const std::string name = e.path().filename().string();
    if (name.rfind("snapshot-", 0) != 0 || e.path().extension() != ".segmap") continue;
    ++*files;
    const uint64_t seq = std::strtoull(name.c_str() + 9, nullptr, 10);
    if (best.empty() || seq > best_seq) { best_seq = seq; best = e.path().string(); }
  }
  return best;
}

// write_file_atomically's temp files in `dir`; with `older_than` > 0, only those last written before it.
size_t temp_files(const std::string& dir, double older_than = 0) {
  size_t n = 0;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(dir, ec))
    n += e.path().filename().string().find(".tmp-") != std::string::npos &&
         (older_than <= 0 || mtime_s(e.path().string()) < older_than);
  return n;
}

}  // namespace

int main(int argc, char** argv) {
  using namespace segmap;
  std::string world, segmapd, json_out;
  int trials = 100;
  double interval_s = 0.25, max_run_s = 4.0;
  uint64_t seed = 1;
  CLI::App app("segmapd killed at random moments while writing snapshots and exports, restarted each time.", "perf_crash");
  app.add_option("--world", world, "a segmap sim output (robot_K folders), replayed at the recorded rate")->required();
  app.add_option("--segmapd", segmapd, "the daemon (default: ../daemon/segmapd beside this program)");
  app.add_option("--trials", trials, "kills (default 100)")
      ->check(command_line::value_check(command_line::Kind::kInteger, 1));
  app.add_option("--snapshot-interval", interval_s, "daemon.snapshot_interval_s (default 0.25)")
      ->check(command_line::value_check(command_line::Kind::kNumber, 0.01));
  app.add_option("--max-run", max_run_s, "a trial runs uniformly 0.3 s to this long before the kill (default 4)")
      ->check(command_line::value_check(command_line::Kind::kNumber, 0.5));
  app.add_option("--seed", seed, "kill times (default 1)");
  app.add_option("--json", json_out, "write the results here");
  if (auto exit_code = command_line::parse(app, argc, argv, "perf_crash")) return *exit_code;
  if (segmapd.empty()) segmapd = (fs::canonical("/proc/self/exe").parent_path().parent_path() / "daemon" / "segmapd").string();
  if (!fs::exists(segmapd)) { std::fprintf(stderr, "perf_crash: no segmapd at %s\n", segmapd.c_str()); return 2; }

  std::vector<std::string> robots;
  for (const auto& e : fs::directory_iterator(world))
    if (e.is_directory() && e.path().filename().string().rfind("robot_", 0) == 0) robots.push_back(e.path().string());
  std::sort(robots.begin(), robots.end());
  if (robots.empty()) { std::fprintf(stderr, "perf_crash: %s holds no robot_K folders\n", world.c_str()); return 2; }

  char templ[] = "/tmp/segmap_crash_XXXXXX";
  if (!::mkdtemp(templ)) { std::perror("perf_crash: mkdtemp"); return 1; }
  const std::string work = templ, state = work + "/state", config = work + "/crash.toml", log = work + "/segmapd.log";
  const std::string export_ply = work + "/exports/map.ply";
  fs::create_directories(work + "/exports");
  {
    std::ofstream c(config);
    c << "[description]\ndescriptor = \"cnn\"\nmodel = \"" SEGMAP_SOURCE_DIR "/models/segmap64.segmapnn\"\nint8 = true\n"
      << "[daemon]\nstate_dir = \"" << state << "\"\nrate = \"recorded\"\nsnapshot_interval_s = " << interval_s
      << "\nsnapshots_kept = 3\nreport_interval_s = 1000\nexport_ply = \"" << export_ply << "\"\n";
    for (const auto& r : robots) c << "[[robot]]\ndir = \"" << r << "\"\n";
  }

  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> run_for(0.3, max_run_s), export_lead(0.0, 1.5);
  size_t loaded = 0, none_yet = 0, not_newest = 0, rejected = 0, foreign = 0, check_failed = 0, export_trials = 0;
  size_t exports_complete = 0, exports_absent = 0, exports_damaged = 0, temp_left = 0, over_interval = 0;
  size_t temp_survived = 0;  // left by an earlier kill and still there once this run had started
  std::vector<double> lost;
  struct Trial {
    double ran_s = 0, lost_s = 0;
    std::string export_state, loaded, newest;
    int check_exit = 0;
    size_t segments = 0, rejected = 0, temps = 0;
  };
  std::vector<Trial> per_trial;
  const auto t_all = std::chrono::steady_clock::now();
  for (int trial = 0; trial < trials; ++trial) {
    const bool with_export = trial % 3 == 2;
    std::error_code ec;
    fs::remove(export_ply, ec);
    const auto start = Clock::now();
    const pid_t pid = spawn({segmapd, "--config", config}, log);
    if (pid < 0) { std::fprintf(stderr, "perf_crash: cannot start %s\n", segmapd.c_str()); return 1; }
    const double run = run_for(rng);
    double lead = 0;
    if (with_export) {
      ++export_trials;
      lead = std::min(run - 0.1, export_lead(rng));
      std::this_thread::sleep_for(std::chrono::duration<double>(run - lead));
      ::kill(pid, SIGUSR1);
    }
    std::this_thread::sleep_for(std::chrono::duration<double>(run - (run - lead) * with_export));
    temp_survived += temp_files(state, seconds_since_epoch(start)) + temp_files(work + "/exports", seconds_since_epoch(start));
    ::kill(pid, SIGKILL);
    const auto killed = Clock::now();
    wait_exit(pid);

    size_t files = 0;
    const std::string newest = newest_snapshot(state, &files);
    const Check c = check_state(segmapd, config, work + "/check.txt");
    const bool ok = c.exit_code == 0;
    check_failed += !ok;
    rejected += c.rejected;
    foreign += c.foreign;
    double lost_s = 0;
    if (!c.loaded.empty()) {
      ++loaded;
      not_newest += c.loaded != newest;
      // What this run had built and no snapshot holds: from the later of its start and the snapshot's write.
      lost_s = seconds_since_epoch(killed) - std::max(mtime_s(c.loaded), seconds_since_epoch(start));
    } else {
      ++none_yet;
      lost_s = std::chrono::duration<double>(killed - start).count();
    }
    lost.push_back(lost_s);
    over_interval += lost_s > interval_s + 0.1;
    const size_t temps = temp_files(state) + temp_files(work + "/exports");
    temp_left += temps;
    std::string export_state = "none";
    if (with_export) {
      if (!fs::exists(export_ply)) {
        ++exports_absent;
        export_state = "absent";
      } else if (io::read_ply(export_ply).ok()) {
        ++exports_complete;
        export_state = "complete";
      } else {
        ++exports_damaged;
        export_state = "damaged";
      }
    }
    per_trial.push_back({run, lost_s, export_state, fs::path(c.loaded).filename().string(),
                         fs::path(newest).filename().string(), c.exit_code, c.segments, c.rejected, temps});
    std::printf("trial %3d: ran %.2f s%s, %s (%zu segments), lost %.3f s%s\n", trial, run,
                with_export ? (", export " + export_state).c_str() : "",
                c.loaded.empty() ? "no snapshot yet" : fs::path(c.loaded).filename().c_str(), c.segments, lost_s,
                ok ? "" : ", CHECK FAILED");
    std::fflush(stdout);
  }
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_all).count();
  std::vector<double> sorted = lost;
  std::sort(sorted.begin(), sorted.end());
  const auto cpu = kernels::detect_cpu_features();
  JsonWriter j;
  j.begin_object()
      .key("cpu").value(cpu.brand).key("world").value(world).key("robots").value(static_cast<uint64_t>(robots.size()))
      .key("trials").value(trials).key("snapshot_interval_s").value(interval_s).key("max_run_s").value(max_run_s)
      .key("seed").value(static_cast<uint64_t>(seed)).key("wall_s").value(wall)
      .key("loaded").value(static_cast<uint64_t>(loaded)).key("no_snapshot_yet").value(static_cast<uint64_t>(none_yet))
      .key("loaded_not_newest").value(static_cast<uint64_t>(not_newest))
      .key("rejected").value(static_cast<uint64_t>(rejected)).key("foreign").value(static_cast<uint64_t>(foreign))
      .key("check_failed").value(static_cast<uint64_t>(check_failed))
      .key("lost_s").begin_object()
      .key("median").value(perf::quantile(sorted, 0.5)).key("p99").value(perf::quantile(sorted, 0.99))
      .key("max").value(sorted.back()).key("over_interval").value(static_cast<uint64_t>(over_interval)).end_object()
      .key("exports").begin_object()
      .key("trials").value(static_cast<uint64_t>(export_trials)).key("complete").value(static_cast<uint64_t>(exports_complete))
      .key("absent").value(static_cast<uint64_t>(exports_absent)).key("damaged").value(static_cast<uint64_t>(exports_damaged))
      .end_object()
      .key("temp_files_left_by_kills").value(static_cast<uint64_t>(temp_left))
      .key("temp_files_surviving_a_restart").value(static_cast<uint64_t>(temp_survived));
  j.key("per_trial").begin_array();
  for (const Trial& t : per_trial)
    j.begin_object()
        .key("ran_s").value(t.ran_s).key("export").value(t.export_state).key("check_exit").value(t.check_exit)
        .key("loaded").value(t.loaded).key("newest").value(t.newest).key("segments").value(static_cast<uint64_t>(t.segments))
        .key("rejected").value(static_cast<uint64_t>(t.rejected)).key("lost_s").value(t.lost_s)
        .key("temp_files").value(static_cast<uint64_t>(t.temps)).end_object();
  j.end_array().end_object();
  std::printf("perf_crash on %s: %d kills in %.0f s; loaded %zu (newest %zu), none yet %zu, rejected %zu, check failed %zu; "
              "lost median %.3f s, max %.3f s (%zu over the interval + 0.1 s); exports %zu: %zu complete, %zu absent, "
              "%zu damaged; temp files left by kills %zu, surviving a restart %zu\n",
              cpu.brand.c_str(), trials, wall, loaded, loaded - not_newest, none_yet, rejected, check_failed,
              perf::quantile(sorted, 0.5), sorted.back(), over_interval, export_trials, exports_complete, exports_absent,
              exports_damaged, temp_left, temp_survived);
  if (!json_out.empty()) {
    auto s = write_file_atomically(json_out, j.str() + "\n");
    if (!s) { std::fprintf(stderr, "perf_crash: %s\n", s.error().c_str()); return 1; }
  }
  std::error_code ec;
  fs::remove_all(work, ec);
  return check_failed == 0 && rejected == 0 && foreign == 0 && not_newest == 0 && exports_damaged == 0 &&
                 temp_survived == 0
             ? 0
             : 1;
}
