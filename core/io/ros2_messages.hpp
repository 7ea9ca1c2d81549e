#pragma once
// The ROS 2 messages a robot's recording carries, decoded from their CDR
// serialisation (XCDR1 with the 4-byte encapsulation header, little- or
// big-endian, fields aligned to their size from the end of that header), as
// rmw writes them into rosbag2 recordings:
//   sensor_msgs/msg/PointCloud2  the scans (any field layout: x, y, z as
//                                float32 or float64, optional intensity of any
//                                numeric type, organised or not);
//   nav_msgs/msg/Odometry        the robot's pose (header frame -> child frame);
//   tf2_msgs/msg/TFMessage       /tf and /tf_static transforms.
// A malformed message is an error naming the byte offset in the message.
#include <Eigen/Geometry>
#include <string>
#include <string_view>
#include <vector>

#include "core/common/point_cloud.hpp"
#include "core/common/result.hpp"

namespace segmap::io::ros2 {

inline constexpr char kPointCloud2[] = "sensor_msgs/msg/PointCloud2";
inline constexpr char kOdometry[] = "nav_msgs/msg/Odometry";
inline constexpr char kTFMessage[] = "tf2_msgs/msg/TFMessage";

struct Header {
  double stamp = 0.0;  // seconds
  std::string frame_id;
};

struct Scan {
  Header header;
  PointCloud cloud;        // the finite points only
  size_t dropped = 0;      // points with a non-finite coordinate (no return, in organised clouds)
};

struct StampedTransform {
  Header header;           // parent frame
  std::string child_frame_id;
  Eigen::Isometry3d parent_T_child = Eigen::Isometry3d::Identity();
};

Result<Scan> decode_point_cloud2(std::string_view cdr);
// The header alone of a message that starts with one (PointCloud2, Odometry):
// a recording's scans are indexed by their stamps without decoding the points.
Result<Header> decode_header(std::string_view cdr);
Result<StampedTransform> decode_odometry(std::string_view cdr);  // the pose; twist and covariances are not read
Result<std::vector<StampedTransform>> decode_tf_message(std::string_view cdr);

}  // namespace segmap::io::ros2
