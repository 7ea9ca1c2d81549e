#pragma once
// Where scans come from on the command line: a KITTI-layout sequence folder,
// a folder of .pcd, .ply or .bin files, or a list of such files.
#include <string>
#include <vector>

#include "core/common/point_cloud.hpp"
#include "core/common/result.hpp"

namespace segmap::io {

struct ScanSource {
  std::vector<std::string> files;
  std::vector<std::string> label_files;   // parallel to files, or empty
  std::vector<Eigen::Isometry3d> poses;   // LiDAR poses parallel to files, or empty (identity)
  std::vector<double> times;              // parallel to files, or empty (10 Hz assumed)
};

Result<ScanSource> open_scan_source(const std::vector<std::string>& inputs);
// Reads a .pcd, .ply (io/ply_scan.hpp) or KITTI .bin scan by extension.
Result<PointCloud> load_scan(const std::string& path);
// Every scan of the inputs (as open_scan_source finds them), in order.
Result<std::vector<PointCloud>> load_scans(const std::vector<std::string>& inputs);

}  // namespace segmap::io
