#pragma once
// The descriptor network's input: a binary 32x32x16 occupancy grid (x, y, z;
// flattened x-major, z fastest, as the reference's row-major (x, y, z)) plus
// the segment's three raw extents in metres.
#include <array>
#include <cstdint>

namespace segmap::kernels {

inline constexpr int kGridX = 32;
inline constexpr int kGridY = 32;
inline constexpr int kGridZ = 16;
inline constexpr int kGridVoxels = kGridX * kGridY * kGridZ;

constexpr int grid_index(int x, int y, int z) { return (x * kGridY + y) * kGridZ + z; }

struct SegmentGrid {
  std::array<uint8_t, kGridVoxels> occupancy{};  // 0 or 1
  std::array<float, 3> scale{};                  // raw aligned extents (x, y, z) in metres
  int occupied = 0;
};

}  // namespace segmap::kernels
