#include "segmap/format/envelope.hpp"

#include <array>
#include <cstring>

namespace segmap::format {

// Slicing-by-8 (eight tables, eight bytes a step): a scan frame of 400k points
// is 6.4 MB, and the socket thread checks every frame of every robot; the
// byte-at-a-time loop would cost it ~15 ms a frame.
uint32_t crc32(const void* data, size_t n, uint32_t crc) {
  static const auto tables = [] {
    std::array<std::array<uint32_t, 256>, 8> t{};
    for (uint32_t i = 0; i < 256; ++i) {
      uint32_t c = i;
      for (int k = 0; k < 8; ++k) c = (c & 1) ? 0xEDB88320u ^ (c >> 1) : c >> 1;
      t[0][i] = c;
    }
    for (uint32_t i = 0; i < 256; ++i)
      for (int s = 1; s < 8; ++s) t[s][i] = (t[s - 1][i] >> 8) ^ t[0][t[s - 1][i] & 0xFF];
    return t;
  }();
  crc = ~crc;
  const auto* p = static_cast<const uint8_t*>(data);
  for (; n >= 8; n -= 8, p += 8) {
    uint32_t lo, hi;
    std::memcpy(&lo, p, 4);  // little-endian, as every x86-64
    std::memcpy(&hi, p + 4, 4);
    lo ^= crc;
    crc = tables[7][lo & 0xFF] ^ tables[6][(lo >> 8) & 0xFF] ^ tables[5][(lo >> 16) & 0xFF] ^ tables[4][lo >> 24] ^
          tables[3][hi & 0xFF] ^ tables[2][(hi >> 8) & 0xFF] ^ tables[1][(hi >> 16) & 0xFF] ^ tables[0][hi >> 24];
  }
  for (; n > 0; --n, ++p) crc = tables[0][(crc ^ *p) & 0xFF] ^ (crc >> 8);
  return ~crc;
}

void begin(std::string* out, const Envelope& e) {
  out->append(e.magic.data(), e.magic.size());
  if (e.version_bytes == 2) {
    const auto v = static_cast<uint16_t>(e.newest);
    out->append(reinterpret_cast<const char*>(&v), 2);
  } else {
    out->append(reinterpret_cast<const char*>(&e.newest), 4);
  }
}

void seal(std::string* out) {
  const uint32_t crc = crc32(out->data(), out->size());
  out->append(reinterpret_cast<const char*>(&crc), 4);
}

bool has_magic(const char* p, const Envelope& e) { return std::memcmp(p, e.magic.data(), e.magic.size()) == 0; }

uint32_t version_at(const char* p, const Envelope& e) {
  if (e.version_bytes == 2) {
    uint16_t v = 0;
    std::memcpy(&v, p + e.magic.size(), 2);
    return v;
  }
  uint32_t v = 0;
  std::memcpy(&v, p + e.magic.size(), 4);
  return v;
}

bool readable_version(uint32_t version, const Envelope& e) { return version >= e.oldest && version <= e.newest; }

bool checksum_ok(const char* p, size_t total) {
  uint32_t stored = 0;
  std::memcpy(&stored, p + total - 4, 4);
  return stored == crc32(p, total - 4);
}

std::string version_refusal(uint32_t version, const Envelope& e) {
  std::string reads = e.oldest == e.newest ? "version " + std::to_string(e.newest)
                                           : "versions " + std::to_string(e.oldest) + " to " + std::to_string(e.newest);
  return std::string(e.what) + " format version " + std::to_string(version) + " (this build reads " + reads + ")";
}

bool open(std::string_view bytes, const Envelope& e, const std::string& name, uint32_t* version, std::string* error) {
  const std::string magic(e.magic);
  if (bytes.size() < e.min_bytes()) {
    *error = name + ": " + std::to_string(bytes.size()) + " bytes are too short for a segmap " + e.what + " file";
    return false;
  }
  if (!has_magic(bytes.data(), e)) {
    *error = name + ": not a segmap " + e.what + " file (bad magic at offset 0, \"" + magic + "\" expected)";
    return false;
  }
  *version = version_at(bytes.data(), e);
  if (!readable_version(*version, e)) {
    *error = name + ": " + version_refusal(*version, e);
    return false;
  }
  if (!checksum_ok(bytes.data(), bytes.size())) {
    *error = name + ": checksum mismatch (file truncated or corrupt)";
    return false;
  }
  return true;
}

}  // namespace segmap::format
