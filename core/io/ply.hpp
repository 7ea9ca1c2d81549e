#pragma once
// Binary little-endian PLY of points, optionally with a colour and a label per
// point (e.g. segment id).
#include <array>
#include <string>
#include <vector>

#include "core/common/point_cloud.hpp"
#include "core/common/result.hpp"

namespace segmap::io {

struct PlyPoints {
  std::vector<Eigen::Vector3f> positions;
  std::vector<std::array<uint8_t, 3>> colours;  // empty or one per position
  std::vector<uint32_t> labels;                 // empty or one per position
};

Status write_ply(const std::string& path, const PlyPoints& points);
// Reads what write_ply writes (vertex x y z float, optional uchar rgb, optional uint label).
Result<PlyPoints> read_ply(const std::string& path);

// A stable, well-spread colour for an id (segment ids in a PLY viewer).
std::array<uint8_t, 3> colour_for_id(uint64_t id);

}  // namespace segmap::io
