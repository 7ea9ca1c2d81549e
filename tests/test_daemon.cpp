// segmapd: its config checks, a start on a foreign map, and the whole daemon
// on simulated robots (exact ground truth) through files and through its
// socket (its queues and wakeups: test_drop_queue.cpp; its snapshot store:
// test_snapshots.cpp).
#include <signal.h>
#include <spawn.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <sys/wait.h>

#include <algorithm>
#include <chrono>
#include <fstream>
#include <map>
#include <random>
#include <set>
#include <sstream>
#include <thread>

#include <spdlog/sinks/ostream_sink.h>
#include <spdlog/spdlog.h>

#include <nlohmann/json.hpp>

#include "core/common/files.hpp"
#include "core/io/kitti.hpp"
#include "core/io/ply.hpp"
#include "core/pipeline/replay.hpp"
#include "core/pipeline/robot.hpp"
#include "daemon/daemon.hpp"
#include "daemon/frame.hpp"
#include "daemon/snapshots.hpp"
#include "segmap/kernels/model.hpp"
#include "sim_dataset.hpp"
#include "recording_support.hpp"
#include "snapshot_support.hpp"
#include "test_support.hpp"
#include "tools/sim/simulate.hpp"

extern char** environ;

namespace segmap {
namespace {

using daemon::Daemon;
using test::small_map;

// ---------------------------------------------------------------- snapshots

// ---------------------------------------------------------------- config

std::shared_ptr<spdlog::logger> capture_log(std::ostringstream* out, const std::string& name) {
  auto sink = std::make_shared<spdlog::sinks::ostream_sink_mt>(*out);
  auto log = std::make_shared<spdlog::logger>(name, sink);
  log->set_level(spdlog::level::info);
  log->flush_on(spdlog::level::info);
  return log;
}

TEST(DaemonConfig, BadKeysTypesCpusAndFilesAreRefusedWithFileAndLine) {
  struct Case {
    std::string text, expected;
  };
  const std::vector<Case> cases = {
      {"[daemon]\nstate_dir = \"/tmp/x\"\nbogus = 1\n", "segmapd.toml:3: daemon.bogus: unknown key"},
      {"[daemon]\n\nqueue_capacity = \"many\"\n", "segmapd.toml:3: daemon.queue_capacity: expected an integer"},
      {"[daemon]\ncpus = [0, -1]\n", "segmapd.toml:2: daemon.cpus: -1 is outside [0, 4095]"},
      {"[daemon]\ncpus = [0, \"one\"]\n", "segmapd.toml:2: daemon.cpus: expected an array of integers"},
      {"[daemon]\ndrop_policy = \"drop_some\"\n", "segmapd.toml:2: daemon.drop_policy: \"drop_some\" is not one of"},
      {"[[robot]]\ndir = \"a\"\nodometry = \"gps\"\n", "segmapd.toml:3: robot[0].odometry: \"gps\" is not one of"},
      {"[[robot]]\ndir = \"a\"\nspeed = 3\n", "segmapd.toml:3: robot[0].speed: unknown key"},
      {"[[robot]]\nname = \"x\"\n", "robot[0]: no dir, no recording and no daemon.socket"},
      {"[[robot]]\ndir = \"a\"\nrecording = \"b.mcap\"\n", "segmapd.toml:3: robot[0]: both dir and recording"},
      {"[[robot]]\nrecording = \"b.bag\"\n", "segmapd.toml:2: robot[0].recording: \"b.bag\" is not an MCAP recording"},
      {"[[robot]]\ndir = \"a\"\npoints_topic = \"/p\"\n", "robot[0]: points_topic, odometry_topic and frame need a recording"},
      {"[[robot]]\ndir = \"a\"\nname = \"x\"\n[[robot]]\ndir = \"b\"\nname = \"x\"\n", "robot[1].name: \"x\" is also robot[0]'s"},
      {"robot = 3\n", "segmapd.toml:1: robot: expected [[robot]] tables"},
      {"[daemon]\nrole = \"relay\"\n", "segmapd.toml:2: daemon.role: \"relay\" is not one of"},
      {"[daemon]\nrole = \"server\"\n[[robot]]\ndir = \"a\"\n", "robot[0]: a server's robots are its edges'"},
      {"[daemon]\nrole = \"server\"\nsocket = \"/tmp/s\"\n", "daemon.socket: a server takes its robots' batches over DDS"},
      {"[daemon]\nrole = \"edge\"\ndds_domain = 233\n", "segmapd.toml:3: daemon.dds_domain: 233 is outside [0, 232]"},
      {"[daemon]\nrole = \"server\"\nrate = \"fast\"\n", "a fast server replays the streams of its [[robot]]s"},
      {"[daemon]\nrole = \"server\"\ndds_max_robots = 0\n", "daemon.dds_max_robots = 0 and no [[robot]] tables"},
  };
  for (const auto& c : cases) {
    auto cfg = parse_config(c.text, "segmapd.toml");
    ASSERT_FALSE(cfg.ok()) << c.text;
    EXPECT_THAT(cfg.error(), testing::HasSubstr(c.expected)) << c.text;
  }
  // What only opening the files can tell: a missing model or replay folder.
  std::ostringstream log_text;
  auto log = capture_log(&log_text, "config");
  auto cfg = parse_config("[description]\ndescriptor = \"cnn\"\nmodel = \"/nonexistent/m.segmapnn\"\n[[robot]]\ndir = \"/tmp\"\n",
                          "segmapd.toml");
  ASSERT_TRUE(cfg.ok()) << cfg.error();
  auto d = Daemon::create(*cfg, "segmapd.toml", log);
  ASSERT_FALSE(d.ok());
  EXPECT_THAT(d.error(), testing::HasSubstr("segmapd.toml:3: description.model: /nonexistent/m.segmapnn"));
  cfg = parse_config("[daemon]\nstate_dir = \"/tmp/x\"\n\n[[robot]]\ndir = \"/nonexistent/robot\"\n", "segmapd.toml");
  ASSERT_TRUE(cfg.ok()) << cfg.error();
  d = Daemon::create(*cfg, "segmapd.toml", log);
  ASSERT_FALSE(d.ok());
  EXPECT_THAT(d.error(), testing::HasSubstr("segmapd.toml:5: robot[0].dir: "));
  cfg = parse_config("[daemon]\nstate_dir = \"/tmp/x\"\n\n[[robot]]\nrecording = \"/nonexistent/r.mcap#/a\"\n", "segmapd.toml");
  ASSERT_TRUE(cfg.ok()) << cfg.error();
  d = Daemon::create(*cfg, "segmapd.toml", log);
  ASSERT_FALSE(d.ok());
  EXPECT_THAT(d.error(), testing::HasSubstr("segmapd.toml:5: robot[0].recording: /nonexistent/r.mcap: No such file"));
}

// ---------------------------------------------------------------- whole daemon

struct World {
  std::vector<std::string> dirs;
  std::vector<std::vector<Eigen::Isometry3d>> poses;
  std::vector<std::vector<double>> times;
};

World simulate(const std::string& route_spec, uint64_t seed, int robots, const std::string& name,
               test::Render sharing = test::Render::kOwn) {
  World w;
  auto route = sim::load_route(route_spec);
  EXPECT_TRUE(route.ok());
  w.dirs = test::simulate_robots(*route, seed, robots, name, 0, 0, sharing);
  for (const auto& d : w.dirs) {
    auto seq = io::open_kitti_sequence(d);
    EXPECT_TRUE(seq.ok());
    w.poses.push_back(seq->poses);
    w.times.push_back(seq->times);
  }
  return w;
}

std::string robots_toml(const World& w) {
  std::string t;
  for (const auto& d : w.dirs) t += "[[robot]]\ndir = \"" + d + "\"\n";
  return t;
}

const char* kCnn = "[description]\ndescriptor = \"cnn\"\nmodel = \"" SEGMAP_SOURCE_DIR "/models/segmap64.segmapnn\"\nint8 = true\n";

struct DaemonRun {
  std::vector<Localization> localizations;
  daemon::DaemonReport report;
  std::string log;
};

// Starts the daemon, lets `during` feed it (sockets), waits for the replay
// to finish (or `until` to hold), stops it.
DaemonRun run_daemon(const std::string& toml, const std::function<bool(const Daemon&)>& until = nullptr,
               const std::function<void()>& during = nullptr, double timeout_s = 300) {
  DaemonRun run;
  auto cfg = parse_config(toml, "test.toml");
  EXPECT_TRUE(cfg.ok()) << cfg.error();
  if (!cfg.ok()) return run;
  std::ostringstream log_text;
  auto log = capture_log(&log_text, "daemon");
  std::mutex mu;  // the test's own collection; the daemon's path stays lock-free
  auto d = Daemon::create(*cfg, "test.toml", log, [&](const Localization& l) {
    std::lock_guard<std::mutex> lock(mu);
    run.localizations.push_back(l);
  });
  EXPECT_TRUE(d.ok()) << d.error();
  if (!d.ok()) return run;
  auto s = (*d)->start();
  EXPECT_TRUE(s.ok()) << s.error();
  std::thread feeder;
  if (during) feeder = std::thread(during);
  const auto t0 = std::chrono::steady_clock::now();
  while (!(until ? until(**d) : (*d)->finished())) {
    if (std::chrono::steady_clock::now() - t0 > std::chrono::duration<double>(timeout_s)) {
      ADD_FAILURE() << "the daemon did not finish within " << timeout_s << " s";
      break;
    }
    EXPECT_TRUE((*d)->healthy(30.0));
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  if (feeder.joinable()) feeder.join();
  EXPECT_TRUE((*d)->stop().ok());
  run.report = (*d)->report();
  run.log = log_text.str();
  return run;
}

// The recorded pose of a keyframe, found by its time: the localizer numbers a
// robot's keyframes by the batches it received, so after a dropped batch the
// keyframe index is no longer the scan index.
const Eigen::Isometry3d& truth_of(const NodeId& n, const World& w, const PoseGraph& graph) {
  const auto& times = w.times[static_cast<size_t>(n.robot)];
  const double t = graph.time(n);
  const auto it = std::lower_bound(times.begin(), times.end(), t - 1e-6);
  EXPECT_TRUE(it != times.end() && std::abs(*it - t) < 1e-6) << "robot " << n.robot << " keyframe at " << t << " s";
  const size_t i = std::min(static_cast<size_t>(it - times.begin()), times.size() - 1);
  return w.poses[static_cast<size_t>(n.robot)][i];
}

bool is_true(const Localization& l, const World& w, const PoseGraph& graph) {
  const Eigen::Isometry3d truth = truth_of(l.a, w, graph).inverse() * truth_of(l.b, w, graph);
  return pose_error(l.a_T_b, truth).is_true();
}

const HistogramSnapshot* stage(const daemon::DaemonReport& r, const std::string& name, int robot) {
  for (const auto& h : r.histograms)
    if (h.stage == name && h.robot == robot) return &h.data;
  return nullptr;
}

// A model swapped under a running service: the newest intact snapshot holds
// descriptors another descriptor made. The start stops (a configuration
// error) and no snapshot is touched; under the settings that made it, it loads.
// Another turn count is not another descriptor.
TEST(DaemonStart, AMapOfAnotherDescriptorStopsTheStartAndStaysOnDisk) {
  const std::string dir = test::temp_dir("snapshots_foreign");
  daemon::SnapshotStore store(dir, 3);
  ASSERT_TRUE(store.open().ok());
  const DescriptorIdentity eigen{"eigen", 0, kEigenFeatureCount, 1};
  for (int i = 1; i <= 3; ++i) ASSERT_TRUE(store.write(small_map(i, eigen)).ok());
  auto files = store.list();
  auto newest = read_file(files[0].path);
  ASSERT_TRUE(write_file_atomically(files[0].path, newest->substr(0, newest->size() / 2)).ok());  // damaged
  std::vector<std::string> before;
  for (const auto& f : files) before.push_back(*read_file(f.path));

  auto cnn = load_descriptor(parse_config(kCnn, "cnn.toml")->front_end.description);
  ASSERT_TRUE(cnn.ok()) << cnn.error();
  Localizer loc{LocalizerParams{}, cnn->identity};
  auto loaded = store.load_newest(&loc);
  EXPECT_FALSE(loaded.found);
  ASSERT_EQ(loaded.rejected.size(), 1u);  // the damaged one: skipped as before
  EXPECT_THAT(loaded.foreign, testing::HasSubstr("snapshot-00000002.segmap: its descriptors were made by eigen features, 7 values, "
                                                 "this configuration describes with cnn, 64 values"));
  EXPECT_EQ(loc.graph().robots().size(), 0u);

  const std::string daemon_toml = "[daemon]\nstate_dir = \"" + dir + "\"\nsocket = \"" + dir + "/s.sock\"\n";
  std::ostringstream log_text;
  auto d = Daemon::create(*parse_config(std::string(kCnn) + daemon_toml, "cnn.toml"), "cnn.toml", capture_log(&log_text, "foreign"));
  ASSERT_TRUE(d.ok()) << d.error();
  auto s = (*d)->start();
  ASSERT_FALSE(s.ok());
  EXPECT_TRUE((*d)->state_conflict());
  EXPECT_THAT(s.error(), testing::HasSubstr("restore the [description] settings that made it, or move the snapshots out of " + dir));
  EXPECT_THAT(log_text.str(), testing::HasSubstr("snapshot not loaded: " + files[0].path));  // the damaged one, still said
  for (size_t i = 0; i < files.size(); ++i) EXPECT_EQ(*read_file(files[i].path), before[i]) << files[i].path;
  EXPECT_EQ(store.list().size(), files.size());

  auto e = Daemon::create(*parse_config(daemon_toml, "eigen.toml"), "eigen.toml", capture_log(&log_text, "eigen"));
  ASSERT_TRUE(e.ok()) << e.error();
  ASSERT_TRUE((*e)->start().ok());
  EXPECT_FALSE((*e)->state_conflict());
  ASSERT_TRUE((*e)->stop().ok());
  EXPECT_THAT(log_text.str(), testing::HasSubstr("map loaded from " + files[1].path));

  // A map of the same model described with 8 turns loads under a 1-turn config: turn counts match each other.
  DescriptorIdentity eight = cnn->identity;
  eight.turns = 8;
  ASSERT_EQ(cnn->identity.turns, 1);
  auto written = store.write(small_map(2, eight));
  ASSERT_TRUE(written.ok());
  Localizer again{LocalizerParams{}, cnn->identity};
  loaded = store.load_newest(&again);
  EXPECT_TRUE(loaded.found) << loaded.foreign;
  EXPECT_EQ(loaded.file.seq, written->seq);
}

TEST(Daemon, FiveRobotsAtTenHertzAreLinkedWithTrueLocalizationsAndCountEveryDrop) {
  // Three laps shared by five robots (0.6 laps each): every robot drives
  // streets that others drive too. The replay runs at the recorded 10 Hz.
  // Whether 2 cores keep up with 5 robots without a drop is a speed
  // question, answered by perf_latency (docs/daemon.md), not here: a loaded
  // or slower machine drops batches at the localization queue, and what
  // this test holds to is that every scan is described, every batch either
  // reaches the localizer or is counted as dropped, and the localizations
  // that come out are true and link every robot.
  const World w = simulate("loop:600:3", 11, 5, "daemon_five");
  const std::string state = test::temp_dir("daemon_five_state");
  const DaemonRun run = run_daemon(std::string(kCnn) + "[daemon]\nstate_dir = \"" + state + "\"\nrate = \"recorded\"\n" +
                             robots_toml(w));
  // The final snapshot holds the map and the keyframes' times.
  daemon::SnapshotStore store(state, 3);
  Localizer loc{LocalizerParams{}};
  ASSERT_TRUE(store.load_newest(&loc).found);
  EXPECT_EQ(loc.map().size(), run.report.map_segments);
  size_t good = 0;
  std::map<int, int> parent;
  std::function<int(int)> find = [&](int x) { return parent.count(x) && parent[x] != x ? find(parent[x]) : x; };
  for (const auto& l : run.localizations) {
    good += is_true(l, w, loc.graph());
    parent[find(l.a.robot)] = find(l.b.robot);
  }
  std::set<int> components;
  for (int r = 0; r < 5; ++r) components.insert(find(r));
  const HistogramSnapshot* e2e = stage(run.report, "end_to_end", 0);
  ASSERT_NE(e2e, nullptr);
  uint64_t batches = 0, dropped = 0;
  for (const auto& rb : run.report.robots) batches += rb.batches, dropped += rb.dropped;
  std::printf("[measured] daemon, 5 robots at 10 Hz: %zu localizations (%zu true), %zu component(s), %llu of %llu "
              "batches dropped; robot 0 end-to-end p50 %.1f ms p99 %.1f ms\n",
              run.localizations.size(), good, components.size(), static_cast<unsigned long long>(dropped),
              static_cast<unsigned long long>(batches + dropped), e2e->quantile(0.5) * 1e3, e2e->quantile(0.99) * 1e3);
  EXPECT_GE(run.localizations.size(), 20u);
  EXPECT_GE(good, run.localizations.size() * 95 / 100) << "false localizations";
  EXPECT_EQ(components.size(), 1u) << "every robot must be linked to the others";
  for (int r = 0; r < 5; ++r) {
    const auto& rb = run.report.robots[static_cast<size_t>(r)];
    EXPECT_EQ(rb.scans, 120u);
    EXPECT_EQ(rb.batches + rb.dropped, 120u) << rb.name << ": a batch neither localized nor counted as dropped";
    EXPECT_GT(rb.batches, 0u) << rb.name;
    // The robot's own stages see every scan; the localizer's, every batch it took.
    for (const char* name : {"ingest", "filter", "voxel", "segment", "preprocess", "describe"}) {
      const HistogramSnapshot* h = stage(run.report, name, r);
      ASSERT_NE(h, nullptr) << name;
      EXPECT_EQ(h->count, 120u) << name << " of robot " << r;
    }
    for (const char* name : {"queue_wait", "match", "verify", "end_to_end"}) {
      const HistogramSnapshot* h = stage(run.report, name, r);
      ASSERT_NE(h, nullptr) << name;
      EXPECT_EQ(h->count, rb.batches) << name << " of robot " << r;
    }
  }
  EXPECT_GT(stage(run.report, "optimise", -1)->count, 0u);
  // The reporter's outputs carry the same figures.
  const std::string prom = Daemon::report_prometheus(run.report);
  EXPECT_THAT(prom, testing::HasSubstr("segmap_stage_latency_seconds_count{stage=\"describe\",robot=\"4\"} 120"));
  EXPECT_THAT(prom, testing::HasSubstr("segmap_dropped_total{robot=\"robot_2\",queue=\"localization\"} " +
                                       std::to_string(run.report.robots[2].dropped)));
  const auto json = nlohmann::json::parse(Daemon::report_json(run.report));
  EXPECT_EQ(json.at("stages").at("end_to_end").at("count").get<uint64_t>(), batches);
  ASSERT_EQ(json.at("robots").size(), run.report.robots.size());
  for (size_t r = 0; r < run.report.robots.size(); ++r) {
    EXPECT_EQ(json.at("robots").at(r).at("batches").get<uint64_t>(), run.report.robots[r].batches);
    EXPECT_EQ(json.at("robots").at(r).at("dropped").get<uint64_t>(), run.report.robots[r].dropped);
  }
  // The heap in use holds at least the map this process built, and is reported as it was measured.
  EXPECT_GT(run.report.heap_in_use_bytes, 1u << 20);
  EXPECT_EQ(json.at("memory").at("heap_in_use_bytes").get<uint64_t>(), run.report.heap_in_use_bytes);
  EXPECT_THAT(prom, testing::HasSubstr("segmap_heap_bytes{state=\"in_use\"} " + std::to_string(run.report.heap_in_use_bytes)));
}

// An idle CNN daemon on `state` (more [daemon] keys in `extra`) asked for
// SIGUSR1's export: the PLY it wrote to `ply`, its log in *log_text.
Result<io::PlyPoints> export_once(const std::string& state, const std::string& extra, const std::string& ply,
                                  std::string* log_text) {
  auto cfg = parse_config(std::string(kCnn) + "[daemon]\nstate_dir = \"" + state + "\"\nsocket = \"" + state +
                              "/s.sock\"\n" + extra + "[[robot]]\nname = \"idle\"\n",
                          "export.toml");
  if (!cfg) return Error{cfg.error()};
  std::ostringstream log;
  auto d = Daemon::create(*cfg, "export.toml", capture_log(&log, "export"));
  if (!d) return Error{d.error()};
  if (auto s = (*d)->start(); !s) return Error{s.error()};
  (*d)->request_export();
  for (int i = 0; i < 3000 && !std::filesystem::exists(ply); ++i) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  if (auto s = (*d)->stop(); !s) return Error{s.error()};
  *log_text = log.str();
  auto points = io::read_ply(ply);
  if (!points) return Error{points.error() + "\n" + *log_text};
  return points;
}

// The fast replay is the deterministic twin of `segmap replay`: same order,
// same localizations, bit for bit. It also exports the map on request.
TEST(Daemon, FastReplayEqualsSegmapReplayAndExportsTheMap) {
  const World w = simulate("loop:600", 7, 2, "daemon_fast", test::Render::kShared);
  const std::string state = test::temp_dir("daemon_fast_state");
  auto cfg = parse_config(std::string(kCnn), "cnn.toml");
  ASSERT_TRUE(cfg.ok());
  auto expected = replay(w.dirs, *cfg);
  ASSERT_TRUE(expected.ok()) << expected.error();
  const std::string toml = std::string(kCnn) + "[daemon]\nstate_dir = \"" + state +
                           "\"\nrate = \"fast\"\noptimise_in_background = false\n" + robots_toml(w);
  const DaemonRun run = run_daemon(toml);
  ASSERT_EQ(run.localizations.size(), expected->localizations.size());
  ASSERT_GE(run.localizations.size(), 5u);
  for (size_t i = 0; i < run.localizations.size(); ++i) {
    const Localization& a = run.localizations[i];
    const Localization& b = expected->localizations[i].localization;
    EXPECT_EQ(a.a.robot, b.a.robot);
    EXPECT_EQ(a.a.index, b.a.index);
    EXPECT_EQ(a.b.robot, b.b.robot);
    EXPECT_EQ(a.b.index, b.b.index);
    EXPECT_TRUE(a.a_T_b.isApprox(b.a_T_b, 1e-9)) << i;
  }
  EXPECT_EQ(run.report.map_segments, expected->map_segments);

  // Restart on the same state: the snapshot loads, and SIGUSR1's export decodes it.
  std::string log_text;
  auto points = export_once(state, "", state + "/map.ply", &log_text);
  ASSERT_TRUE(points.ok()) << points.error();
  // (The newest snapshot: a run slower than the snapshot interval, under a sanitizer, writes more than the final one.)
  EXPECT_THAT(log_text, testing::HasSubstr("map loaded from " + state + "/snapshot-0000000"));
  EXPECT_GT(points->positions.size(), 1000u);
  EXPECT_THAT(log_text, testing::HasSubstr("points at decoder probability >= 0.75 -> " + state + "/map.ply"));

  // daemon.export_threshold: a lower one decodes a superset of the voxels.
  auto more = export_once(state, "export_ply = \"" + state + "/low.ply\"\nexport_threshold = 0.5\n", state + "/low.ply",
                          &log_text);
  ASSERT_TRUE(more.ok()) << more.error();
  EXPECT_THAT(log_text, testing::HasSubstr("points at decoder probability >= 0.50 -> " + state + "/low.ply"));
  EXPECT_GT(more->positions.size(), points->positions.size());
}

// [[robot]] recording: two robots' topics in one ROS 2 recording (written by
// the MCAP authors' writer) replay through the daemon as their folders do.
TEST(Daemon, RobotsOfAnMcapRecordingReplayAsTheirFolders) {
  SEGMAP_REQUIRE_RECORDING_WRITER();
  const World w = simulate("loop:30", 7, 2, "daemon_recording");
  const std::string state = test::temp_dir("daemon_recording_state");
  const std::string bag = state + "/fleet.mcap";
  ASSERT_EQ(test::write_recording(bag, "--compression lz4 --robot " + w.dirs[0] + "=/robot0 --robot " + w.dirs[1] + "=/robot1"), "");
  auto cfg = parse_config(std::string(kCnn), "cnn.toml");
  ASSERT_TRUE(cfg.ok());
  auto expected = replay(w.dirs, *cfg);
  ASSERT_TRUE(expected.ok()) << expected.error();
  const std::string toml = std::string(kCnn) + "[daemon]\nstate_dir = \"" + state +
                           "\"\nrate = \"fast\"\noptimise_in_background = false\n"
                           "[[robot]]\nrecording = \"" + bag + "#/robot0\"\n"
                           "[[robot]]\nrecording = \"" + bag + "\"\npoints_topic = \"/robot1/velodyne_points\"\n"
                           "odometry_topic = \"/robot1/odom\"\n";
  const DaemonRun run = run_daemon(toml);
  EXPECT_THAT(run.log, testing::HasSubstr(bag + "#/robot0, 15 scans"));
  EXPECT_EQ(run.report.map_segments, expected->map_segments);
  EXPECT_GT(run.report.map_segments, 10u);
  EXPECT_EQ(run.localizations.size(), expected->localizations.size());
}

// Recorded rate: scans are handed over at their time stamps, a robot's start
// offset delays it (lower bounds only: pacing can be late, never early).
TEST(Daemon, RecordedRateKeepsTimeStampsAndStartOffsets) {
  const World w = simulate("loop:20", 4, 2, "daemon_offset");  // 10 scans each, 0.9 s of time stamps
  const std::string state = test::temp_dir("daemon_offset_state");
  const auto t0 = std::chrono::steady_clock::now();
  const DaemonRun run = run_daemon("[daemon]\nstate_dir = \"" + state + "\"\nrate = \"recorded\"\n[[robot]]\ndir = \"" +
                                   w.dirs[0] + "\"\n[[robot]]\ndir = \"" + w.dirs[1] + "\"\nstart_offset_s = 1.5\n");
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_EQ(run.report.robots[0].scans, 10u);
  EXPECT_EQ(run.report.robots[1].scans, 10u);
  EXPECT_GE(wall, 1.5 + 0.9) << "robot 1 cannot finish before its offset plus its 0.9 s of scans";
}

// ---------------------------------------------------------------- socket

int spawn(const std::vector<std::string>& args) {
  std::vector<char*> argv;
  for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  pid_t pid = 0;
  EXPECT_EQ(posix_spawn(&pid, argv[0], nullptr, nullptr, argv.data(), environ), 0) << args[0];
  return pid;
}

int wait_exit(int pid) {
  int status = 0;
  waitpid(pid, &status, 0);
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}

TEST(Daemon, SocketFedBySegmapSendGivesTheLocalizationsOfFileReplay) {
  const World w = simulate("loop:600", 7, 2, "daemon_socket", test::Render::kShared);
  const std::string state = test::temp_dir("daemon_socket_state");
  const std::string sock = state + "/segmapd.sock";
  auto cfg = parse_config(std::string(kCnn), "cnn.toml");
  auto expected = replay(w.dirs, *cfg);
  ASSERT_TRUE(expected.ok()) << expected.error();
  // Two live robots sent at 10 Hz. Whether a machine keeps up with that is
  // a speed question (perf_latency); this test asks whether the socket path
  // computes what the file replay computes. So the queues hold all 300
  // frames of a robot (nothing can drop, however slow or loaded the machine
  // is: CI runs tests in parallel), and the merge wait outlasts any lag
  // one robot can have behind the other, which keeps the replay's time order;
  // no frame is too old to be worth localizing (stale_after_s = 0).
  const std::string toml = std::string(kCnn) + "[daemon]\nstate_dir = \"" + state + "\"\nsocket = \"" + sock +
                           "\"\nqueue_capacity = 300\nmerge_wait_s = 300.0\nstale_after_s = 0\noptimise_in_background = false\n"
                           "[[robot]]\nname = \"alpha\"\n[[robot]]\nname = \"bravo\"\n";
  std::atomic<bool> sent{false};
  const DaemonRun run = run_daemon(
      toml,
      [&](const Daemon& d) {
        const auto r = d.report();
        return sent.load() && r.robots[0].batches == 300 && r.robots[1].batches == 300;
      },
      [&] {
        const int a = spawn({SEGMAP_CLI, "send", w.dirs[0], "--socket", sock, "--robot", "0", "--rate", "10"});
        const int b = spawn({SEGMAP_CLI, "send", w.dirs[1], "--socket", sock, "--robot", "1", "--rate", "10"});
        EXPECT_EQ(wait_exit(a), 0);
        EXPECT_EQ(wait_exit(b), 0);
        sent = true;
      },
      400);
  std::set<std::pair<size_t, size_t>> got, want;
  for (const auto& l : run.localizations) got.insert({l.b.index * 10 + l.b.robot, l.a.index * 10 + l.a.robot});
  for (const auto& l : expected->localizations)
    want.insert({l.localization.b.index * 10 + l.localization.b.robot, l.localization.a.index * 10 + l.localization.a.robot});
  std::printf("[measured] socket: %zu localizations, file replay: %zu\n", got.size(), want.size());
  EXPECT_EQ(got, want);
  EXPECT_EQ(run.report.frames_accepted, 600u);
  EXPECT_EQ(run.report.frames_rejected, 0u);
  for (const auto& rb : run.report.robots) EXPECT_EQ(rb.input_dropped + rb.dropped, 0u) << rb.name;
}

// segmap send --loop: the recording sent again and again, each pass's stamps
// after the last's, as one robot driving on (what perf_soak runs for minutes).
TEST(Daemon, SegmapSendLoopsARecordingOnInTime) {
  const World w = simulate("loop:60", 3, 1, "daemon_send_loop");
  const std::string state = test::temp_dir("daemon_send_loop_state");
  const std::string sock = state + "/segmapd.sock";
  const size_t n = w.times[0].size();
  const std::string toml = "[daemon]\nstate_dir = \"" + state + "\"\nsocket = \"" + sock +
                           "\"\nqueue_capacity = 300\nstale_after_s = 0\n[[robot]]\nname = \"live\"\n";
  std::atomic<bool> sent{false};
  const DaemonRun run = run_daemon(
      toml, [&](const Daemon& d) { return sent.load() && d.report().robots[0].batches == 3 * n; },
      [&] {
        const int a = spawn({SEGMAP_CLI, "send", w.dirs[0], "--socket", sock, "--robot", "0", "--rate", "0", "--loop", "3"});
        EXPECT_EQ(wait_exit(a), 0);
        sent = true;
      },
      120);
  const daemon::RobotReport& r = run.report.robots[0];
  EXPECT_EQ(run.report.frames_accepted, 3 * n);
  EXPECT_EQ(r.scans, 3 * n);
  EXPECT_EQ(r.bad_scans + r.odometry_skipped + r.stale_frames + r.input_dropped + r.dropped, 0u);
  // The front end took every pass as time going on: its scans' histogram counts them all.
  const HistogramSnapshot* ingest = stage(run.report, "ingest", 0);
  ASSERT_NE(ingest, nullptr);
  EXPECT_EQ(ingest->count, 3 * n);
}

int connect_to(const std::string& path) {
  const int fd = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
  sockaddr_un addr{};
  addr.sun_family = AF_UNIX;
  std::memcpy(addr.sun_path, path.c_str(), path.size() + 1);
  for (int i = 0; i < 200; ++i) {
    if (::connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) == 0) return fd;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ADD_FAILURE() << "cannot connect to " << path;
  return fd;
}

void send_bytes(int fd, const std::string& b) {
  size_t done = 0;
  while (done < b.size()) {
    const ssize_t n = ::send(fd, b.data() + done, b.size() - done, MSG_NOSIGNAL);
    ASSERT_GT(n, 0);
    done += static_cast<size_t>(n);
  }
}

TEST(Daemon, MalformedTruncatedAndOversizedFramesAreCountedAndServingGoesOn) {
  const World w = simulate("loop:60", 3, 1, "daemon_frames");
  auto seq = io::open_kitti_sequence(w.dirs[0]);
  ASSERT_TRUE(seq.ok());
  const std::string state = test::temp_dir("daemon_frames_state");
  const std::string sock = state + "/segmapd.sock";
  // Every good frame is described, however long it waits (stale_after_s = 0: a sanitizer's slowness).
  const std::string toml = "[daemon]\nstate_dir = \"" + state + "\"\nsocket = \"" + sock +
                           "\"\nmax_points_per_frame = 200000\nstale_after_s = 0\n[[robot]]\nname = \"live\"\n";
  auto frame_of = [&](size_t i, uint16_t robot) {
    daemon::Frame f;
    f.robot = robot;
    f.time = 0.1 * static_cast<double>(i);
    f.pose = seq->poses[i];
    f.points = *io::read_kitti_bin(seq->scan_files[i]);
    return daemon::encode_frame(f);
  };
  const DaemonRun run = run_daemon(
      toml, [&](const Daemon& d) { return d.report().robots[0].scans == 20; },
      [&] {
        // One connection with everything that can go wrong, then good frames.
        const int fd = connect_to(sock);
        send_bytes(fd, std::string(1000, 'x'));                            // garbage: resynchronise
        std::string bad_crc = frame_of(0, 0);
        bad_crc[bad_crc.size() / 2] ^= 1;
        send_bytes(fd, bad_crc);                                           // checksum
        std::string huge = frame_of(1, 0);
        const uint32_t too_many = 50'000'000;
        std::memcpy(huge.data() + 112, &too_many, 4);
        send_bytes(fd, huge.substr(0, 4096));                              // oversized: refused from the header
        send_bytes(fd, frame_of(2, 7));                                    // a robot the daemon does not have
        for (size_t i = 0; i < 10; ++i) send_bytes(fd, frame_of(i, 0));
        // A second connection dies in the middle of a frame.
        const int fd2 = connect_to(sock);
        send_bytes(fd2, frame_of(10, 0).substr(0, 5000));
        ::close(fd2);
        for (size_t i = 10; i < 20; ++i) send_bytes(fd, frame_of(i, 0));
        ::close(fd);
      },
      120);
  EXPECT_EQ(run.report.robots[0].scans, 20u);
  EXPECT_EQ(run.report.frames_accepted, 21u);  // 20 + the unknown robot's (parsed, then refused)
  EXPECT_EQ(run.report.frames_unknown_robot, 1u);
  EXPECT_GE(run.report.frames_rejected, 3u);   // garbage, checksum, oversized
  EXPECT_EQ(run.report.socket_connections, 2u);
  // By reason, in the report and its JSON.
  const daemon::FrameRefusals& refused = run.report.frames_refused;
  EXPECT_GE(refused.bad_magic, 1u);
  EXPECT_EQ(refused.bad_checksum, 1u);
  EXPECT_EQ(refused.too_large, 1u);
  EXPECT_EQ(refused.cut_off, 1u) << "the second connection closed mid-frame";
  const auto json = nlohmann::json::parse(Daemon::report_json(run.report));
  EXPECT_EQ(json["frames"]["refused"]["too_large"], 1);
  EXPECT_EQ(json["frames"]["refused"]["cut_off"], 1);
  EXPECT_THAT(Daemon::report_prometheus(run.report), testing::HasSubstr("segmap_frames_refused_total{reason=\"cut_off\"} 1"));
}

// A burst of frames faster than the front end takes them: those whose turn
// comes later than stale_after_s after they arrived are dropped and counted,
// every frame is accounted for, and what is kept waited less than the bound.
TEST(Daemon, StaleFramesAreDroppedCountedAndWhatIsKeptIsFresh) {
  const World w = simulate("loop:60", 3, 1, "daemon_frames");
  auto seq = io::open_kitti_sequence(w.dirs[0]);
  ASSERT_TRUE(seq.ok());
  const std::string state = test::temp_dir("daemon_stale_state");
  const std::string sock = state + "/segmapd.sock";
  const double bound_s = 0.15;
  // The service's descriptor (8 turns of the int8 CNN) on every point: tens of ms a scan.
  const std::string toml = std::string(kCnn) + "turns = 8\n[filter]\ndecimate = false\n[daemon]\nstate_dir = \"" + state + "\"\nsocket = \"" + sock +
                           "\"\nqueue_capacity = 64\nstale_after_s = " + std::to_string(bound_s) +
                           "\n[[robot]]\nname = \"live\"\n";
  constexpr size_t kFrames = 40;
  std::vector<std::string> frames;
  for (size_t i = 0; i < kFrames; ++i) {
    daemon::Frame f;
    f.time = 0.1 * static_cast<double>(i);
    f.pose = seq->poses[i];
    f.points = *io::read_kitti_bin(seq->scan_files[i]);
    frames.push_back(daemon::encode_frame(f));
  }
  const auto accounted = [](const daemon::RobotReport& r) {
    return r.scans + r.stale_frames + r.input_dropped == kFrames && r.batches + r.stale_batches + r.dropped == r.scans;
  };
  const DaemonRun run = run_daemon(
      toml, [&](const Daemon& d) { return accounted(d.report().robots[0]); },
      [&] {
        const int fd = connect_to(sock);
        for (const auto& f : frames) send_bytes(fd, f);
        ::close(fd);
      },
      120);
  const daemon::RobotReport& r = run.report.robots[0];
  EXPECT_TRUE(accounted(r)) << r.scans << " scans, " << r.stale_frames << " stale frames";
  std::cout << "[measured] " << r.scans << " scans, " << r.stale_frames << " stale frames, " << r.stale_batches
            << " stale batches, " << r.batches << " localized\n";
  EXPECT_EQ(run.report.frames_accepted, kFrames);
  EXPECT_GE(r.scans, 1u);
  EXPECT_GE(r.stale_frames, 5u) << "a burst of 40 frames outruns a front end of tens of ms a scan and a 50 ms bound";
  const HistogramSnapshot* ingest = stage(run.report, "ingest", 0);
  ASSERT_NE(ingest, nullptr);
  EXPECT_EQ(ingest->count, r.scans);
  EXPECT_LE(ingest->max, bound_s);
  // A batch localized was taken up within the bound of its frame's arrival: its
  // end-to-end latency is at most the bound and its own localization.
  const HistogramSnapshot* e2e = stage(run.report, "end_to_end", 0);
  ASSERT_NE(e2e, nullptr);
  EXPECT_EQ(e2e->count, r.batches);
  double localizing_s = 0.01;
  for (const char* name : {"match", "verify", "optimise"})
    if (const HistogramSnapshot* h = stage(run.report, name, 0)) localizing_s += h->max;
  EXPECT_LE(e2e->max, bound_s + localizing_s);
  EXPECT_THAT(run.log, testing::HasSubstr("(stale_after_s 0.150): dropped (1 so far)"));
  const std::string prometheus = Daemon::report_prometheus(run.report);
  EXPECT_THAT(prometheus, testing::HasSubstr("segmap_stale_total{robot=\"live\",queue=\"input\"} " + std::to_string(r.stale_frames)));
}

// ---------------------------------------------------------------- crashes

TEST(Daemon, KillNineWhileWritingSnapshotsAlwaysLeavesALoadableMap) {
  // The replay is killed within 2 s: any world will do, so the shared one.
  const World w = simulate("loop:600", 7, 2, "daemon_kill", test::Render::kShared);
  const std::string state = test::temp_dir("daemon_kill_state");
  const std::string cfg_path = state + "/kill.toml";
  // A snapshot every 20 ms: most kills land in or near a write.
  std::ofstream(cfg_path) << "[daemon]\nstate_dir = \"" << state << "/state\"\nrate = \"fast\"\n"
                          << "snapshot_interval_s = 0.02\nsnapshots_kept = 2\nreport_interval_s = 1000\n"
                          << robots_toml(w);
  std::mt19937 rng(42);
  int loaded = 0;
  for (int trial = 0; trial < 12; ++trial) {
    const int pid = spawn({SEGMAPD, "--config", cfg_path});
    std::this_thread::sleep_for(std::chrono::milliseconds(300 + rng() % 1500));
    ::kill(pid, SIGKILL);
    wait_exit(pid);
    const std::string out = state + "/check.txt";
    const std::string cmd = std::string(SEGMAPD) + " --config " + cfg_path + " --check-state > " + out;
    ASSERT_EQ(std::system(cmd.c_str()), 0) << "trial " << trial;
    const auto text = read_file(out);
    ASSERT_TRUE(text.ok());
    EXPECT_THAT(*text, testing::Not(testing::HasSubstr("rejected"))) << "trial " << trial << ": " << *text;
    loaded += text->find("loaded: ") != std::string::npos;
  }
  std::printf("[measured] 12 kill -9 trials: a snapshot loaded after %d\n", loaded);
  EXPECT_GE(loaded, 10);
}

// ---------------------------------------------------------------- reload

TEST(Daemon, ReloadAppliesLiveKeysAndNamesThoseThatNeedARestart) {
  const std::string state = test::temp_dir("daemon_reload");
  const std::string base = "[daemon]\nstate_dir = \"" + state + "\"\nsocket = \"" + state + "/s.sock\"\n";
  auto cfg = parse_config(base + "[[robot]]\nname = \"live\"\n", "a.toml");
  ASSERT_TRUE(cfg.ok()) << cfg.error();
  std::ostringstream log_text;
  auto d = Daemon::create(*cfg, "a.toml", capture_log(&log_text, "reload"));
  ASSERT_TRUE(d.ok()) << d.error();
  ASSERT_TRUE((*d)->start().ok());
  auto next = parse_config(base + "log_level = \"warn\"\ncpus = [0]\nexport_threshold = 0.6\n[matching]\nknn = 10\n" +
                               "[[robot]]\nname = \"live\"\n",
                           "a.toml");
  ASSERT_TRUE(next.ok()) << next.error();
  (*d)->reload(*next);
  EXPECT_EQ((*d)->config().localization.matching.knn, 10);
  EXPECT_EQ((*d)->config().daemon.export_threshold, 0.6);
  EXPECT_TRUE((*d)->config().daemon.cpus.empty());
  ASSERT_TRUE((*d)->stop().ok());
  EXPECT_THAT(log_text.str(), testing::HasSubstr("reload: matching.knn applied"));
  EXPECT_THAT(log_text.str(), testing::HasSubstr("reload: daemon.log_level applied"));
  EXPECT_THAT(log_text.str(), testing::HasSubstr("reload: daemon.export_threshold applied"));
  EXPECT_THAT(log_text.str(), testing::HasSubstr("reload: daemon.cpus changed but needs a restart"));
}

}  // namespace
}  // namespace segmap
