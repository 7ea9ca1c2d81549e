// ROS 2 MCAP recordings (io/mcap, io/ros2_messages, io/recording) against
// files written by the format authors' own writer from simulated robots: the
// scans, stamps and poses read back equal the KITTI folders they came from,
// whatever the compression, field layout or pose source; broken files are
// refused with their offset; a replay of a recording equals the replay of its
// folders.
#include <fstream>
#include <random>

#include "core/io/kitti.hpp"
#include "core/io/recording.hpp"
#include "core/pipeline/replay.hpp"
#include "recording_support.hpp"
#include "sim_dataset.hpp"

namespace segmap {
namespace {

using testing::HasSubstr;

// Two robots on a short loop (15 scans each), rendered once for the file.
const std::vector<std::string>& robots() {
  static const std::vector<std::string> dirs = test::simulate_robots(sim::loop_route(30), 7, 2, "recording_loop");
  return dirs;
}

std::string bag(const std::string& name, const std::string& args) {
  static const std::string dir = test::temp_dir("recordings");
  const std::string out = dir + "/" + name + ".mcap";
  if (!std::filesystem::exists(out)) {
    const std::string error = test::write_recording(out, args);
    EXPECT_EQ(error, "");
  }
  return out;
}

std::string two_robots(const std::string& extra) {
  return extra + " --robot " + robots()[0] + "=/robot0 --robot " + robots()[1] + "=/robot1";
}

void expect_same_pose(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b, double tol, const std::string& what) {
  EXPECT_LT((a.translation() - b.translation()).norm(), tol) << what;
  EXPECT_LT((a.linear() - b.linear()).norm(), tol) << what;
}

// Scan by scan: the recording's points, stamps and poses are the folder's.
void expect_recording_is_folder(const io::Recording& rec, const std::string& dir, bool truth, const std::string& what) {
  auto seq = io::open_kitti_sequence(dir);
  ASSERT_TRUE(seq.ok()) << seq.error();
  ASSERT_EQ(rec.size(), seq->scan_files.size()) << what;
  ASSERT_EQ(rec.odometry.size(), rec.size()) << what;
  EXPECT_EQ(rec.poses.size(), truth ? rec.size() : 0u) << what;
  for (size_t i = 0; i < rec.size(); ++i) {
    const std::string at = what + " scan " + std::to_string(i);
    EXPECT_NEAR(rec.times[i], seq->times[i], 1e-9) << at;
    expect_same_pose(rec.odometry[i], seq->odometry[i], 1e-9, at + " odometry");
    if (truth) expect_same_pose(rec.poses[i], seq->poses[i], 1e-9, at + " truth");
    auto got = io::read_scan(rec, i);
    auto want = io::read_kitti_bin(seq->scan_files[i]);
    ASSERT_TRUE(got.ok()) << got.error();
    ASSERT_TRUE(want.ok()) << want.error();
    ASSERT_EQ(got->size(), want->size()) << at;
    EXPECT_EQ(got->x, want->x) << at;
    EXPECT_EQ(got->y, want->y) << at;
    EXPECT_EQ(got->z, want->z) << at;
    EXPECT_EQ(got->intensity, want->intensity) << at;
  }
}

TEST(Recording, EveryCompressionReadsBackTheFoldersScansStampsAndPoses) {
  SEGMAP_REQUIRE_RECORDING_WRITER();
  ASSERT_EQ(robots().size(), 2u);
  for (const std::string compression : {"lz4", "zstd", "none"}) {
    const std::string file = bag("two_" + compression, two_robots("--truth --distractor --compression " + compression));
    for (int r = 0; r < 2; ++r) {
      io::RecordingTopics topics;
      topics.truth = "ground_truth";  // under the robot's namespace
      auto rec = io::open_recording(file + "#/robot" + std::to_string(r), topics);
      ASSERT_TRUE(rec.ok()) << rec.error();
      EXPECT_TRUE(rec->notes.empty()) << rec->notes.front();
      expect_recording_is_folder(*rec, robots()[static_cast<size_t>(r)], true, compression + " robot " + std::to_string(r));
    }
    // Topics named outright pick the same robot.
    io::RecordingTopics named;
    named.points = "/robot1/velodyne_points";
    named.odometry = "/robot1/odom";
    auto rec = io::open_recording(file, named);
    ASSERT_TRUE(rec.ok()) << rec.error();
    expect_recording_is_folder(*rec, robots()[1], false, compression + " named topics");
  }
}

// An organised cloud (rows with NaN holes, float64 x y z, fields out of order),
// poses from /tf at half the scan rate, the LiDAR mounted off the robot's frame
// (/tf_static): the finite points, the mounting applied, the poses between two
// samples interpolated.
TEST(Recording, OrganisedCloudsAndTfAtHalfRateGiveTheLidarsScansAndPoses) {
  SEGMAP_REQUIRE_RECORDING_WRITER();
  const std::string file = bag("tf_organised", "--tf --organised --odometry-every 2 --compression zstd --robot " + robots()[0]);
  auto rec = io::open_recording(file);
  ASSERT_TRUE(rec.ok()) << rec.error();
  EXPECT_TRUE(rec->notes.empty()) << rec->notes.front();
  auto seq = io::open_kitti_sequence(robots()[0]);
  ASSERT_TRUE(seq.ok());
  ASSERT_EQ(rec->size(), seq->scan_files.size());
  EXPECT_TRUE(rec->poses.empty());
  for (size_t i = 0; i < rec->size(); ++i) {
    const std::string at = "scan " + std::to_string(i);
    auto got = io::read_scan(*rec, i);
    auto want = io::read_kitti_bin(seq->scan_files[i]);
    ASSERT_TRUE(got.ok()) << got.error();
    EXPECT_EQ(got->x, want->x) << at;
    EXPECT_EQ(got->z, want->z) << at;
    EXPECT_EQ(got->intensity, want->intensity) << at;
    if (i % 2 == 0 || i + 1 == rec->size()) {
      expect_same_pose(rec->odometry[i], seq->odometry[i], 1e-9, at);
    } else {
      // Halfway between two samples: the mean position, and within the drift of a 0.1 s step of the truth.
      const Eigen::Vector3d mid = 0.5 * (seq->odometry[i - 1].translation() + seq->odometry[i + 1].translation());
      EXPECT_LT((rec->odometry[i].translation() - mid).norm(), 1e-6) << at;
      expect_same_pose(rec->odometry[i], seq->odometry[i], 0.02, at);
    }
  }
  // The robot's frame named outright: the same poses; the LiDAR's own frame has none on /tf.
  io::RecordingTopics base;
  base.frame = "base_link";
  auto named = io::open_recording(file, base);
  ASSERT_TRUE(named.ok()) << named.error();
  ASSERT_EQ(named->size(), rec->size());
  for (size_t i = 0; i < rec->size(); ++i) expect_same_pose(named->odometry[i], rec->odometry[i], 1e-12, "base_link");
  base.frame = "velodyne";
  auto lidar = io::open_recording(file, base);
  ASSERT_FALSE(lidar.ok());
  EXPECT_THAT(lidar.error(), HasSubstr("/tf holds no pose of velodyne"));
}

// Big-endian CDR messages with big-endian points (is_bigendian), in both cloud
// layouts: the same scans, stamps and poses as the little-endian files.
TEST(Recording, BigEndianMessagesAndPointsReadAsTheLittleEndianOnes) {
  SEGMAP_REQUIRE_RECORDING_WRITER();
  const std::string plain = bag("big_endian", "--big-endian --truth --compression zstd --robot " + robots()[1]);
  io::RecordingTopics truth;
  truth.truth = "/ground_truth";
  auto rec = io::open_recording(plain, truth);
  ASSERT_TRUE(rec.ok()) << rec.error();
  expect_recording_is_folder(*rec, robots()[1], true, "big-endian");
  const std::string organised = bag("big_endian_organised", "--big-endian --organised --tf --compression none --robot " + robots()[1]);
  auto tf = io::open_recording(organised);
  ASSERT_TRUE(tf.ok()) << tf.error();
  EXPECT_TRUE(tf->notes.empty()) << tf->notes.front();
  expect_recording_is_folder(*tf, robots()[1], false, "big-endian organised, /tf");
}

TEST(Recording, AmbiguousMissingAndForeignTopicsAreRefusedNamingWhatTheFileHolds) {
  SEGMAP_REQUIRE_RECORDING_WRITER();
  const std::string file = bag("two_lz4", two_robots("--truth --distractor --compression lz4"));
  auto ambiguous = io::open_recording(file);
  ASSERT_FALSE(ambiguous.ok());
  EXPECT_THAT(ambiguous.error(), HasSubstr("2 sensor_msgs/msg/PointCloud2 topics: name one with --points-topic"));
  EXPECT_THAT(ambiguous.error(), HasSubstr("/robot1/velodyne_points (sensor_msgs/msg/PointCloud2)"));
  io::RecordingTopics log;
  log.points = "/rosout";
  auto foreign = io::open_recording(file, log);
  ASSERT_FALSE(foreign.ok());
  EXPECT_THAT(foreign.error(), HasSubstr("topic /rosout carries rcl_interfaces/msg/Log, not sensor_msgs/msg/PointCloud2"));
  io::RecordingTopics missing;
  missing.odometry = "/robot0/wheel_odom";
  auto none = io::open_recording(file + "#/robot0", missing);
  ASSERT_FALSE(none.ok());
  EXPECT_THAT(none.error(), HasSubstr("no topic /robot0/wheel_odom (it holds"));
  // Two Odometry topics under a robot: the truth topic is not taken for odometry.
  io::RecordingTopics no_truth;
  auto two = io::open_recording(file + "#/robot0", no_truth);
  ASSERT_FALSE(two.ok());
  EXPECT_THAT(two.error(), HasSubstr("2 nav_msgs/msg/Odometry topics under /robot0"));
}

std::string read_bytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

void write_bytes(const std::string& path, const std::string& bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

// Truncated at any point, or any byte of its data section flipped: refused,
// naming the file and an offset; never read as a shorter or different robot.
TEST(Recording, TruncatedAndDamagedRecordingsAreRefusedWithTheOffset) {
  SEGMAP_REQUIRE_RECORDING_WRITER();
  const std::string file = bag("one_none", "--compression none --robot " + robots()[0]);
  const std::string bytes = read_bytes(file);
  auto intact = io::mcap::open(file);
  ASSERT_TRUE(intact.ok()) << intact.error();
  ASSERT_FALSE(intact->chunks.empty());
  const std::string damaged = file + ".damaged.mcap";
  std::mt19937_64 rng(11);
  for (int trial = 0; trial < 40; ++trial) {
    const size_t cut = std::uniform_int_distribution<size_t>(0, bytes.size() - 1)(rng);
    write_bytes(damaged, bytes.substr(0, cut));
    auto r = io::open_recording(damaged);
    ASSERT_FALSE(r.ok()) << "cut at " << cut;
    EXPECT_THAT(r.error(), HasSubstr(damaged)) << cut;
    if (cut >= 25) {
      EXPECT_THAT(r.error(), HasSubstr("truncated")) << cut;
    }
  }
  // The data section ends where the summary begins: the last chunk's end.
  const io::mcap::Chunk& last = intact->chunks.back();
  const uint64_t data_end = last.records_offset + last.records_size;
  for (int trial = 0; trial < 40; ++trial) {
    const size_t at = std::uniform_int_distribution<size_t>(8, data_end - 1)(rng);
    std::string flipped = bytes;
    flipped[at] = static_cast<char>(flipped[at] ^ 0x10);
    write_bytes(damaged, flipped);
    auto r = io::open_recording(damaged);
    ASSERT_FALSE(r.ok()) << "byte " << at << " flipped";
    EXPECT_THAT(r.error(), HasSubstr(damaged + ": offset ")) << at;
  }
  // A point's byte: the chunk's CRC names the chunk.
  const io::mcap::MessageRef& first = intact->messages.front();
  std::string flipped = bytes;
  const uint64_t point = intact->chunks[static_cast<size_t>(first.chunk)].records_offset + first.offset + first.size / 2;
  flipped[point] = static_cast<char>(flipped[point] ^ 0x01);
  write_bytes(damaged, flipped);
  auto r = io::open_recording(damaged);
  ASSERT_FALSE(r.ok());
  EXPECT_THAT(r.error(), HasSubstr("offset " + std::to_string(intact->chunks[static_cast<size_t>(first.chunk)].record_offset) +
                                   ": chunk CRC-32"));
  // Not a recording at all.
  write_bytes(damaged, read_bytes(robots()[0] + "/velodyne/000000.bin"));
  auto bin = io::open_recording(damaged);
  ASSERT_FALSE(bin.ok());
  EXPECT_THAT(bin.error(), HasSubstr("not an MCAP recording"));
}

// The whole pipeline on a recording of two robots equals it on their folders.
TEST(Recording, ReplayOfARecordingEqualsReplayOfItsFolders) {
  SEGMAP_REQUIRE_RECORDING_WRITER();
  const std::string file = bag("two_zstd", two_robots("--truth --distractor --compression zstd"));
  Config config;
  auto folders = replay(robots(), config);
  ASSERT_TRUE(folders.ok()) << folders.error();
  ReplayOptions options;
  options.topics.truth = "ground_truth";
  auto recorded = replay({file + "#/robot0", file + "#/robot1"}, config, options);
  ASSERT_TRUE(recorded.ok()) << recorded.error();
  ASSERT_EQ(recorded->robots.size(), 2u);
  EXPECT_EQ(recorded->map_segments, folders->map_segments);
  EXPECT_GT(recorded->map_segments, 10u);
  EXPECT_EQ(recorded->localizations.size(), folders->localizations.size());
  for (size_t r = 0; r < 2; ++r) {
    const ReplayRobot& a = recorded->robots[r];
    const ReplayRobot& b = folders->robots[r];
    EXPECT_EQ(a.scans, b.scans);
    EXPECT_EQ(a.segments, b.segments);
    EXPECT_TRUE(a.has_truth);
    EXPECT_NEAR(a.ate_optimised_m, b.ate_optimised_m, 1e-6);
    ASSERT_EQ(a.optimised.size(), b.optimised.size());
    for (size_t i = 0; i < a.optimised.size(); ++i)
      expect_same_pose(a.optimised[i].pose, b.optimised[i].pose, 1e-6, "robot " + std::to_string(r) + " pose " + std::to_string(i));
  }
}

}  // namespace
}  // namespace segmap
