#pragma once
// One number of a point-cloud file's binary body, read as double: the PCD and
// PLY readers' field types ('F' floating, 'I' signed, 'U' unsigned) of 1, 2,
// 4 or 8 bytes, in little-endian files or (swap) big-endian ones.
#include <algorithm>
#include <cstdint>
#include <cstring>

namespace segmap::io {

inline double load_number(const char* p, char kind, int size, bool swap = false) {
  unsigned char b[8];
  std::memcpy(b, p, static_cast<size_t>(size));
  if (swap) std::reverse(b, b + size);
  switch (kind) {
    case 'F':
      if (size == 4) { float v; std::memcpy(&v, b, 4); return v; }
      { double v; std::memcpy(&v, b, 8); return v; }
    case 'I':
      if (size == 1) { int8_t v; std::memcpy(&v, b, 1); return v; }
      if (size == 2) { int16_t v; std::memcpy(&v, b, 2); return v; }
      if (size == 4) { int32_t v; std::memcpy(&v, b, 4); return v; }
      { int64_t v; std::memcpy(&v, b, 8); return static_cast<double>(v); }
    default:
      if (size == 1) return b[0];
      if (size == 2) { uint16_t v; std::memcpy(&v, b, 2); return v; }
      if (size == 4) { uint32_t v; std::memcpy(&v, b, 4); return v; }
      { uint64_t v; std::memcpy(&v, b, 8); return static_cast<double>(v); }
  }
}

}  // namespace segmap::io
