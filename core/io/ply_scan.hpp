#pragma once
// PLY point clouds as scans, as other tools write them: ascii,
// binary_little_endian or binary_big_endian; the vertex element with x, y, z
// of any numeric type (float and double the usual ones), an optional
// intensity (`intensity`, `scalar_intensity` or `reflectance`, any case), any
// other scalar properties skipped; elements after the vertices (faces of a
// mesh) ignored. A non-finite coordinate is an error, as in the PCD and KITTI
// readers. Errors name the file and the vertex, and the byte offset of a binary body.
#include <string>

#include "core/common/point_cloud.hpp"
#include "core/common/result.hpp"

namespace segmap::io {

Result<PointCloud> read_ply_scan(const std::string& path);
// The same from the file's bytes (`name` in errors).
Result<PointCloud> parse_ply_scan(const std::string& bytes, const std::string& name);

}  // namespace segmap::io
