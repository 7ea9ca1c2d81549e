#pragma once
// A robot's recording, as `segmap replay`, `segmap send` and segmapd's
// [[robot]] take it: a KITTI-layout folder, or the topics of a ROS 2 MCAP
// recording (io/mcap.hpp): the scans of a sensor_msgs/msg/PointCloud2 topic,
// each given the robot's pose at its stamp from a nav_msgs/msg/Odometry topic
// or from /tf (interpolated between the two nearest samples, the LiDAR's
// mounting from /tf_static), optionally the true pose from a second Odometry
// topic (a simulator's ground truth).
#include <string>
#include <vector>

#include "core/common/point_cloud.hpp"
#include "core/common/result.hpp"
#include "core/io/mcap.hpp"

namespace segmap::io {

// Which topics of an MCAP recording are this robot's. A topic name without a
// leading '/' is taken under `ns`.
struct RecordingTopics {
  std::string ns;        // "/robot0": only topics under it are candidates
  std::string points;    // PointCloud2; empty: the only one (under ns)
  std::string odometry;  // Odometry, or a TFMessage topic such as "/tf"; empty: the only Odometry topic, else /tf
  std::string frame;     // with /tf: the robot's frame; empty: the clouds' frame, or its parent in /tf_static
  std::string truth;     // Odometry of the true pose; empty: none
  // The longest gap between two pose samples a scan's pose is interpolated
  // across; a scan in a longer gap (or outside the samples) is skipped.
  double max_pose_gap_s = 1.0;
};

struct Recording {
  std::string source;                       // the folder or the file
  std::vector<double> times;                // one per scan, seconds, increasing
  std::vector<Eigen::Isometry3d> poses;     // the LiDAR's true pose per scan, or empty
  std::vector<Eigen::Isometry3d> odometry;  // the LiDAR's recorded pose per scan, or empty
  std::vector<std::string> scan_files;      // a folder's scans: KITTI velodyne/*.bin (or .pcd, .ply)
  mcap::File mcap;                          // a recording's...
  std::vector<mcap::MessageRef> clouds;     // ...cloud message per scan
  std::vector<std::string> notes;           // what a user should know: scans skipped, mountings assumed

  size_t size() const { return times.size(); }
  // The recorded pose of scan i: odometry, else the true pose (a KITTI folder
  // with only poses.txt); false when the recording has neither.
  bool has_recorded_poses() const { return !odometry.empty() || !poses.empty(); }
  const Eigen::Isometry3d& recorded_pose(size_t i) const { return odometry.empty() ? poses[i] : odometry[i]; }
};

// "bag.mcap", "bag.mcap#/robot0" (the namespace of that robot's topics), or
// a folder in the KITTI layout.
bool is_recording_file(const std::string& input);
// `topics` applies to an MCAP input; its namespace, when empty, comes from the
// input's "#/ns" suffix.
Result<Recording> open_recording(const std::string& input, RecordingTopics topics = {});
// Scan i's points (the LiDAR frame).
Result<PointCloud> read_scan(const Recording& recording, size_t i);

}  // namespace segmap::io
