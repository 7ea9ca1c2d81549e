#pragma once
// The live input's wire format: one scan of one robot per frame, over a UNIX
// stream socket. Little-endian:
//
//   offset size
//        0    4  magic "SGMF"
//        4    2  u16 version (1)
//        6    2  u16 robot id
//        8    8  f64 timestamp, seconds
//       16   96  f64[12] odometry pose of the sensor, the top 3x4 of the matrix, row-major
//      112    4  u32 point count
//      116    4  u32 flags: bit 0 = points carry intensity
//      120    -  points: f32 x, y, z (, intensity) each, sensor frame
//      end    4  u32 CRC-32 of everything before it
//
// The parser takes bytes as they arrive, in pieces of any size. A point count
// above the limit is refused from the header alone, before anything is
// allocated; a bad magic makes it resynchronise on the next "SGMF"; every
// refused frame is counted by reason and the stream goes on.
#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "core/common/point_cloud.hpp"
#include "segmap/format/envelope.hpp"

namespace segmap::daemon {

// The shared envelope (segmap/format/envelope.hpp) with a 4-byte magic and a
// 16-bit version, so that a frame's header stays 8-byte aligned.
inline constexpr format::Envelope kFrameEnvelope{"SGMF", 2, 1, 1, "frame"};
inline constexpr size_t kFrameHeaderBytes = 120;

struct Frame {
  uint16_t robot = 0;
  double time = 0.0;
  Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
  PointCloud points;
};

std::string encode_frame(const Frame& f, bool with_intensity = true);

struct FrameStats {
  uint64_t frames = 0;                 // accepted
  uint64_t bad_magic = 0;              // resynchronisations (bytes skipped counted below)
  uint64_t skipped_bytes = 0;
  uint64_t bad_version = 0, too_large = 0, bad_checksum = 0, bad_values = 0;
  uint64_t rejected() const { return bad_magic + bad_version + too_large + bad_checksum + bad_values; }
};

class FrameParser {
 public:
  explicit FrameParser(uint32_t max_points = 400000) : max_points_(max_points) {}
  // Appends the complete, valid frames found in `bytes` (and what was
  // buffered before) to `out`; refusals are counted and the reason of the
  // last one kept.
  void feed(const char* bytes, size_t n, std::vector<Frame>* out);
  const FrameStats& stats() const { return stats_; }
  const std::string& last_error() const { return last_error_; }
  size_t buffered() const { return buffer_.size() - start_; }

 private:
  bool parse_one(std::vector<Frame>* out);  // false: needs more bytes
  void reject(uint64_t* counter, std::string why, size_t skip);
  uint32_t max_points_;
  std::string buffer_;
  size_t start_ = 0;
  bool resyncing_ = false;  // skipping the remains of a refused frame
  FrameStats stats_;
  std::string last_error_;
};

}  // namespace segmap::daemon
