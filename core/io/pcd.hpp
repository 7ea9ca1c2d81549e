#pragma once
// PCD v0.7 reader (DATA ascii and binary; binary_compressed is refused with a
// clear message). Fields may come in any order; x, y, z are required,
// intensity is read when present. Non-finite points and headers that disagree
// with the data are errors naming the file and byte offset / line.
#include <string>

#include "core/common/point_cloud.hpp"
#include "core/common/result.hpp"

namespace segmap::io {

Result<PointCloud> read_pcd(const std::string& path);
// The same parser over bytes already in memory; `name` labels the errors.
Result<PointCloud> parse_pcd(const std::string& bytes, const std::string& name);

}  // namespace segmap::io
