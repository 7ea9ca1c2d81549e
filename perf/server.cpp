// How many robots one segmapd server carries at 10 Hz: recorded batch streams
// (what edges publish, core/io/batch_file.hpp) published over DDS on this
// machine's loopback, each robot at its recorded rate, into a real `segmapd`
// server process; per robot count, the server's end-to-end latency (batch
// published -> its localization done), drops, stale batches, localizations.
// The publisher shares the machine with the server (a few % of a core).
//
//   perf_server --world DIR | --batches DIR [--descriptor int8] [--robots 10,25,50]
//               [--set section.key=value]... [--repeats 3] [--dds-domain D] [--segmapd PATH] [--keep DIR]
//               [--json out.json]
// --world: robot_K folders (segmap sim --robots K): each robot's scans go
// through the edge's own robot step and are recorded to DIR/batches/ first;
// --batches: batches-<robot>.smbt files an edge recorded (daemon.dds_record_batches,
// made with the same --descriptor). A robot count above the streams there is skipped.
#include <signal.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <thread>

#include <nlohmann/json.hpp>

#include "core/common/command_line.hpp"
#include "core/common/files.hpp"
#include "core/common/json.hpp"
#include "core/config/config.hpp"
#include "core/io/batch_file.hpp"
#include "core/io/recording.hpp"
#include "core/pipeline/robot.hpp"
#include "dds/transport.hpp"
#include "dds/wire.hpp"
#include "perf/config_sections.hpp"
#include "perf/process.hpp"
#include "perf/stats.hpp"
#include "segmap/kernels/cpu_features.hpp"

namespace {

using namespace segmap;
namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

struct Stream {
  std::string robot;
  std::vector<BatchRecord> records;  // the last one is the end of stream
};

// Each robot_K folder through the edge's robot step, recorded as an edge records it.
Status record_world(const std::string& world, const Config& config, const DescriptorModel& model, const std::string& dir) {
  for (int k = 0; fs::exists(world + "/robot_" + std::to_string(k)); ++k) {
    const std::string name = "robot_" + std::to_string(k);
    auto rec = io::open_recording(world + "/" + name);
    if (!rec) return Error{rec.error()};
    RobotPipeline robot(config, config.odometry.source, k, model);
    BatchFileWriter w;
    if (auto s = w.open(dir + "/batches-" + name + ".smbt"); !s) return s;
    for (size_t i = 0; i < rec->size(); ++i) {
      auto scan = io::read_scan(*rec, i);
      if (!scan) return Error{scan.error()};
      const Eigen::Isometry3d pose = rec->has_recorded_poses() ? rec->recorded_pose(i) : Eigen::Isometry3d::Identity();
      if (auto s = w.record(robot.step(*scan, rec->times[i], pose)); !s) return s;
    }
    if (auto s = w.end(); !s) return s;
    std::fprintf(stderr, "perf_server: recorded %s: %zu batches\n", name.c_str(), rec->size());
  }
  return Status::Ok();
}

Result<std::vector<Stream>> read_streams(const std::string& dir) {
  std::vector<Stream> streams;
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(dir))
    if (e.path().extension() == ".smbt" && e.path().filename().string().rfind("batches-", 0) == 0) files.push_back(e.path());
  // robot_2 before robot_10
  std::sort(files.begin(), files.end(), [](const fs::path& a, const fs::path& b) {
    const std::string x = a.stem().string(), y = b.stem().string();
    return x.size() != y.size() ? x.size() < y.size() : x < y;
  });
  for (const auto& f : files) {
    Stream s;
    s.robot = f.stem().string().substr(8);
    if (auto r = read_batch_file(f.string(), &s.records); !r) return Error{r.error()};
    if (s.records.empty() || !s.records.back().end_of_stream) return Error{f.string() + ": the recorded stream does not end"};
    streams.push_back(std::move(s));
  }
  if (streams.empty()) return Error{dir + ": no batches-<robot>.smbt recordings"};
  return streams;
}

struct Outcome {
  int robots = 0;
  bool completed = false;  // every stream ended and localized
  int server_exit = 0;
  double publish_late_p99_ms = 0;  // how late the publisher was against the schedule
  uint64_t write_retries = 0;      // writes that waited out their blocking time and went again
  nlohmann::json report;           // the server's latency.json at its exit
  size_t localizations = 0;
};

// One server, `n` robots: the first n streams published at their recorded
// rate (robot j shifted by j/n of a scan period, as robots are not in step).
Result<Outcome> run(const std::vector<Stream>& streams, int n, perf::Sections sections,
                    const DescriptorIdentity& identity, const std::string& segmapd, const std::string& work, int domain) {
  const std::string dir = work + "/server_" + std::to_string(n);
  fs::remove_all(dir);
  fs::create_directories(dir);
  auto& daemon = sections["daemon"];
  // Snapshots every 2 s: the default 60 s would fall outside a run.
  for (const char* line : {"role = \"server\"", "rate = \"recorded\"", "report_interval_s = 1", "snapshot_interval_s = 2",
                           "log_level = \"warn\""})
    daemon.push_back(line);
  daemon.push_back("dds_domain = " + std::to_string(domain));
  daemon.push_back("state_dir = \"" + dir + "\"");
  std::string toml = perf::to_toml(sections);
  for (int j = 0; j < n; ++j) toml += "[[robot]]\nname = \"" + streams[static_cast<size_t>(j)].robot + "\"\n";
  if (auto s = write_file_atomically(dir + "/server.toml", toml, false); !s) return Error{s.error()};
  wire::DdsParams params;
  params.domain = domain;
  auto participant = wire::Participant::create(params);
  if (!participant) return Error{participant.error()};
  using Kind = wire::Endpoint::Kind;
  auto batches = wire::Endpoint::create(*participant, &segmap_wire_SegmentBatch_desc, wire::kBatchTopic, Kind::kWriter);
  if (!batches) return Error{batches.error()};
  auto acks = wire::Endpoint::create(*participant, &segmap_wire_Ack_desc, wire::kAckTopic, Kind::kReader);
  if (!acks) return Error{acks.error()};

  const pid_t server = perf::spawn({segmapd, "--config", dir + "/server.toml"}, dir + "/server.log");
  if (server < 0) return Error{"cannot start " + segmapd};
  Outcome o;
  o.robots = n;
  // Ready: the server acknowledges every robot (it acknowledges each one every half second).
  std::vector<bool> heard(static_cast<size_t>(n), false);
  auto take_acks = [&] {
    acks->take([&](const void* sample) {
      const auto& a = *static_cast<const segmap_wire_Ack*>(sample);
      for (int j = 0; j < n; ++j)
        if (streams[static_cast<size_t>(j)].robot == a.robot) heard[static_cast<size_t>(j)] = true;
    });
  };
  const auto start = Clock::now();
  while (std::count(heard.begin(), heard.end(), true) < n && Clock::now() - start < std::chrono::seconds(60)) {
    acks->wait_for_data(0.2);
    take_acks();
  }
  if (std::count(heard.begin(), heard.end(), true) < n) {
    ::kill(server, SIGTERM);
    perf::wait_exit(server);
    return Error{"the server did not come up within 60 s (" + dir + "/server.log)"};
  }

  // Every batch of every robot in one schedule, by its due time.
  struct Due {
    double t;
    int robot;
    size_t index;
  };
  std::vector<Due> due;
  for (int j = 0; j < n; ++j) {
    const auto& recs = streams[static_cast<size_t>(j)].records;
    const double t0 = recs.front().batch.time, shift = 0.1 * j / n;
    for (size_t i = 0; i < recs.size(); ++i) {
      const double t = recs[i].end_of_stream ? due.back().t + 0.1 : recs[i].batch.time - t0 + shift;
      due.push_back({t, j, i});
    }
  }
  std::stable_sort(due.begin(), due.end(), [](const Due& a, const Due& b) { return a.t < b.t; });
  wire::WireOptions options;
  options.int8_descriptors = identity.method == "cnn";
  std::vector<double> late_ms;
  wire::OutgoingBatch out;
  const auto t_start = Clock::now() + std::chrono::milliseconds(200);
  for (const Due& d : due) {
    const auto when = t_start + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(d.t));
    std::this_thread::sleep_until(when);
    late_ms.push_back(std::chrono::duration<double, std::milli>(Clock::now() - when).count());
    const Stream& s = streams[static_cast<size_t>(d.robot)];
    if (auto e = wire::to_wire(s.records[d.index], s.robot, identity, options, &out); !e) return Error{e.error()};
    // A server that falls behind fills its reader's history and a write waits
    // (1 s at most); as an edge does, the publisher tries again, and counts it.
    for (int attempt = 0;; ++attempt) {
      const Status e = batches->write(&out.message());
      if (e) break;
      ++o.write_retries;
      if (attempt == 60) return Error{s.robot + ": " + e.error() + " for a minute"};
    }
    take_acks();
  }
  std::sort(late_ms.begin(), late_ms.end());
  o.publish_late_p99_ms = late_ms[static_cast<size_t>(0.99 * static_cast<double>(late_ms.size() - 1))];
  // Done: every batch localized, dropped or stale (the server's report, once a second).
  uint64_t total = 0;
  for (int j = 0; j < n; ++j) total += streams[static_cast<size_t>(j)].records.size() - 1;
  const auto end_wait = Clock::now() + std::chrono::seconds(60);
  const std::string report_path = dir + "/latency.json";
  while (Clock::now() < end_wait) {
    uint64_t done = 0, dropped = 0;
    try {
      std::ifstream in(report_path);
      const auto r = nlohmann::json::parse(in);
      for (const auto& robot : r.at("robots"))
        done += robot.at("batches").get<uint64_t>(), dropped += robot.at("dropped").get<uint64_t>() +
                                                                 robot.at("stale_batches").get<uint64_t>();
    } catch (const std::exception&) {
    }
    if (done + dropped >= total) {
      o.completed = true;
      break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(250));
  }
  ::kill(server, SIGTERM);
  o.server_exit = perf::wait_exit(server);
  try {
    std::ifstream in(report_path);
    o.report = nlohmann::json::parse(in);
  } catch (const std::exception& e) {
    return Error{report_path + ": " + e.what()};
  }
  std::ifstream events(dir + "/localizations.jsonl");
  for (std::string line; std::getline(events, line);) o.localizations += !line.empty();
  return o;
}

}  // namespace

int main(int argc, char** argv) {
  std::string world, batches_dir, descriptor = "int8", robots_list = "10,25,50", json_out;
  std::string segmapd = SEGMAP_BINARY_DIR "/daemon/segmapd";
  CLI::App app("How many robots at 10 Hz one segmapd server carries: recorded batch streams over DDS.", "perf_server");
  auto* w = app.add_option("--world", world, "a segmap sim output with robot_K folders: recorded first, to DIR/batches");
  app.add_option("--batches", batches_dir, "batches-<robot>.smbt recordings (daemon.dds_record_batches)")->excludes(w);
  app.add_option("--descriptor", descriptor, "eigen, fp32 or int8, xK for K turns (default int8: the shipped model at one turn)");
  app.add_option("--robots", robots_list, "robot counts, comma-separated (default 10,25,50)");
  std::vector<std::string> sets;
  app.add_option("--set", sets, "section.key=value added to the edges' and the server's configuration (repeatable)")
      ->check(perf::check_set);
  app.add_option("--segmapd", segmapd, "the segmapd binary (default: this build's)");
  std::string keep;
  int repeats = 3;
  int domain = 1 + static_cast<int>(::getpid() % 200);
  app.add_option("--dds-domain", domain, "the DDS domain of the runs (default: from the pid, 1-200)")->check(CLI::Range(0, 232));
  app.add_option("--repeats", repeats, "runs per robot count; the median p99 decides (default 3)")->check(CLI::Range(1, 100));
  app.add_option("--keep", keep, "keep each run's server folder (config, log, latency.json, localizations) in DIR/server_N");
  app.add_option("--json", json_out, "write the results here");
  if (auto exit_code = command_line::parse(app, argc, argv, "perf_server")) return *exit_code;
  if (world.empty() == batches_dir.empty()) { std::fprintf(stderr, "perf_server: give --world or --batches\n"); return 2; }
  std::vector<int> counts;
  for (std::stringstream ss(robots_list); ss.good();) {
    std::string item;
    std::getline(ss, item, ',');
    try { counts.push_back(std::stoi(item)); } catch (const std::exception&) {
      std::fprintf(stderr, "perf_server: --robots: '%s' is not a count\n", item.c_str());
      return 2;
    }
  }
  perf::Sections sections;
  perf::add_descriptor(descriptor, SEGMAP_SOURCE_DIR "/models/segmap64.segmapnn", &sections);
  for (const std::string& kv : sets) perf::add_set(kv, &sections);
  const std::string descriptor_toml = perf::to_toml(sections);
  const std::string work =
      keep.empty() ? (fs::temp_directory_path() / ("perf_server_" + std::to_string(::getpid()))).string() : keep;
  fs::create_directories(work);
  if (auto s = write_file_atomically(work + "/descriptor.toml", descriptor_toml, false); !s) {
    std::fprintf(stderr, "perf_server: %s\n", s.error().c_str());
    return 1;
  }
  auto config = load_config(work + "/descriptor.toml");
  if (!config) { std::fprintf(stderr, "perf_server: %s\n", config.error().c_str()); return 2; }
  auto model = load_descriptor(config->front_end.description);
  if (!model) { std::fprintf(stderr, "perf_server: %s\n", model.error().c_str()); return 2; }
  if (!world.empty()) {
    batches_dir = world + "/batches";
    fs::create_directories(batches_dir);
    if (auto s = record_world(world, *config, *model, batches_dir); !s) {
      std::fprintf(stderr, "perf_server: %s\n", s.error().c_str());
      return 1;
    }
  }
  auto streams = read_streams(batches_dir);
  if (!streams) { std::fprintf(stderr, "perf_server: %s\n", streams.error().c_str()); return 1; }

  JsonWriter j;
  j.begin_object().key("cpu").value(kernels::detect_cpu_features().brand);
  j.key("cores").value(static_cast<uint64_t>(std::thread::hardware_concurrency()));
  j.key("descriptor").value(descriptor).key("streams").value(static_cast<uint64_t>(streams->size()));
  j.key("budget_ms").value(100.0).key("runs").begin_array();
  int carried = 0;
  for (int n : counts) {
    if (n < 1 || static_cast<size_t>(n) > streams->size()) {
      std::fprintf(stderr, "perf_server: %d robots: only %zu streams recorded, skipped\n", n, streams->size());
      continue;
    }
    // This machine is noisy: each count runs --repeats times; the median p99 decides.
    std::vector<double> p99s, p50s;
    bool all_clean = true;
    j.begin_object().key("robots").value(n).key("trials").begin_array();
    for (int t = 0; t < repeats; ++t) {
      auto o = run(*streams, n, sections, model->identity, segmapd, work, domain);
      if (!o) { std::fprintf(stderr, "perf_server: %d robots: %s\n", n, o.error().c_str()); return 1; }
      const auto& e2e = o->report.at("stages").at("end_to_end");
      uint64_t batches = 0, dropped = 0, stale = 0;
      double worst_p99 = 0;
      for (const auto& r : o->report.at("robots")) {
        batches += r.at("batches").get<uint64_t>();
        dropped += r.at("dropped").get<uint64_t>();
        stale += r.at("stale_batches").get<uint64_t>();
        if (r.contains("stages") && r.at("stages").contains("end_to_end"))
          worst_p99 = std::max(worst_p99, r.at("stages").at("end_to_end").at("p99_ms").get<double>());
      }
      const double p99 = e2e.at("p99_ms").get<double>(), p50 = e2e.at("p50_ms").get<double>();
      p99s.push_back(p99);
      p50s.push_back(p50);
      all_clean = all_clean && o->completed && o->server_exit == 0 && dropped == 0 && stale == 0;
      j.begin_object().key("completed").value(o->completed).key("server_exit").value(o->server_exit);
      j.key("batches_localized").value(batches).key("dropped").value(dropped).key("stale").value(stale);
      j.key("end_to_end").begin_object().key("p50_ms").value(p50).key("p99_ms").value(p99);
      j.key("max_ms").value(e2e.at("max_ms").get<double>()).key("worst_robot_p99_ms").value(worst_p99).end_object();
      j.key("verify_p99_ms").value(o->report.at("stages").at("verify").at("p99_ms").get<double>());
      j.key("queue_wait_p99_ms").value(o->report.at("stages").at("queue_wait").at("p99_ms").get<double>());
      j.key("localizations").value(static_cast<uint64_t>(o->localizations));
      j.key("map_segments").value(o->report.at("map_segments").get<uint64_t>());
      j.key("publisher_late_p99_ms").value(o->publish_late_p99_ms).key("write_retries").value(o->write_retries).end_object();
      std::printf("perf_server: %3d robots: end to end p50 %.1f p99 %.1f max %.1f ms (worst robot p99 %.1f), %llu batches, "
                  "%llu dropped, %llu stale, %zu localizations\n",
                  n, p50, p99, e2e.at("max_ms").get<double>(), worst_p99, static_cast<unsigned long long>(batches),
                  static_cast<unsigned long long>(dropped), static_cast<unsigned long long>(stale), o->localizations);
      std::fflush(stdout);
    }
    const double median_p99 = perf::quantile(p99s, 0.5);
    const bool within = all_clean && median_p99 <= 100.0;
    if (within) carried = std::max(carried, n);
    j.end_array().key("median_p50_ms").value(perf::quantile(p50s, 0.5)).key("median_p99_ms").value(median_p99);
    j.key("within_budget").value(within).end_object();
    std::printf("perf_server: %3d robots: median p99 %.1f ms over %d runs: %s\n", n, median_p99, repeats,
                within ? "within budget" : "OVER BUDGET");
  }
  j.end_array().key("robots_within_budget").value(carried).end_object();
  if (keep.empty()) fs::remove_all(work);
  if (!json_out.empty()) {
    if (auto s = write_file_atomically(json_out, j.str() + "\n"); !s) {
      std::fprintf(stderr, "perf_server: %s\n", s.error().c_str());
      return 1;
    }
  }
  return 0;
}
