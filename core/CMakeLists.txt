# The algorithms, one folder per pipeline stage in the order data flows.
add_library(segmap_core STATIC
  common/files.cpp
  common/json.cpp
  common/latency_histogram.cpp
  common/point_cloud.cpp
  io/batch_file.cpp
  io/kitti.cpp
  io/map_file.cpp
  io/mcap.cpp
  io/pcd.cpp
  io/ply.cpp
  io/ply_scan.cpp
  io/recording.cpp
  io/ros2_messages.cpp
  io/scan_source.cpp
  io/text_lines.cpp
  io/trajectory.cpp
  filter/filter.cpp
  local_map/dynamic_voxel_grid.cpp
  segmentation/incremental_segmenter.cpp
  description/eigen_features.cpp
  description/descriptor_identity.cpp
  description/preprocess.cpp
  description/segment_history.cpp
  description/turns.cpp
  matching/target_map.cpp
  recognition/recognition.cpp
  recognition/refine.cpp
  backend/pose_graph.cpp
  odometry/drift.cpp
  odometry/icp_odometry.cpp
  pipeline/front_end.cpp
  pipeline/localizer.cpp
  pipeline/reconstruction.cpp
  pipeline/batch.cpp
  pipeline/replay.cpp
  pipeline/robot.cpp
  config/config.cpp
  config/schema.cpp
)
target_include_directories(segmap_core PUBLIC ${PROJECT_SOURCE_DIR})
find_package(Ceres REQUIRED)
find_package(nlohmann_json 3 REQUIRED)  # what JsonWriter builds and prints (core/common/json.hpp)
target_link_libraries(segmap_core PUBLIC segmap_kernels Eigen3::Eigen
                      PRIVATE tomlplusplus::tomlplusplus Ceres::ceres lz4 zstd nlohmann_json::nlohmann_json)
