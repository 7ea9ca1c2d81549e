#pragma once
// KITTI odometry layout: velodyne/NNNNNN.bin (float32 x y z reflectance),
// labels/NNNNNN.label (SemanticKITTI: class in the low 16 bits, instance in the
// high 16), poses.txt (3x4 row-major per line), calib.txt (key: values),
// times.txt (seconds per line). Every malformed input is an error that names
// the file and the offending byte offset or line.
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "core/common/point_cloud.hpp"
#include "core/common/result.hpp"

namespace segmap::io {

Result<PointCloud> read_kitti_bin(const std::string& path);
Result<PointCloud> parse_kitti_bin(const std::string& bytes, const std::string& name);

// Reads labels; `expected_points` (the scan's size) must match the file.
Result<std::vector<uint32_t>> read_semantic_kitti_labels(const std::string& path, size_t expected_points);
inline uint16_t semantic_class(uint32_t label) { return static_cast<uint16_t>(label & 0xFFFFu); }
inline uint16_t instance_id(uint32_t label) { return static_cast<uint16_t>(label >> 16); }

// Each line: 12 numbers, the row-major top 3x4 of a pose.
Result<std::vector<Eigen::Isometry3d>> read_kitti_poses(const std::string& path);
Result<std::vector<double>> read_kitti_times(const std::string& path);
// "key: v1 v2 ..." lines.
Result<std::map<std::string, std::vector<double>>> read_kitti_calib(const std::string& path);
Result<Eigen::Isometry3d> calib_transform(const std::map<std::string, std::vector<double>>& calib,
                                          const std::string& key, const std::string& file);

// A robot's recording in the KITTI odometry layout.
struct KittiSequence {
  std::string dir;
  std::vector<std::string> scan_files;   // sorted velodyne/*.bin
  std::vector<std::string> label_files;  // parallel to scan_files, or empty
  std::vector<double> times;             // seconds; empty when times.txt is absent
  // LiDAR poses in the world frame (poses.txt converted with calib Tr when present:
  // T_lidar = Tr^-1 * T_cam * Tr). Empty when poses.txt is absent.
  std::vector<Eigen::Isometry3d> poses;
  std::vector<Eigen::Isometry3d> odometry;  // odometry.txt (simulator), same convention
};

// A scan without its label file is an error, unless `partial_labels`: then
// its entry in label_files is empty (real data labelled in part).
Result<KittiSequence> open_kitti_sequence(const std::string& dir, bool partial_labels = false);

}  // namespace segmap::io
