#pragma once
// The envelope every segmap format shares: a magic at offset 0, a little-endian
// version right after it, the format's body, and a CRC-32 (IEEE 802.3, as zlib)
// of everything before it in the last 4 bytes. Map files, dataset files, model
// files and the socket's scan frames all carry it, so a file is recognised,
// refused from a newer build, or caught truncated in one way, with one wording.
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

namespace segmap::format {

uint32_t crc32(const void* data, size_t n, uint32_t crc = 0);

struct Envelope {
  std::string_view magic;  // 4 or 8 bytes
  int version_bytes = 4;   // 2 or 4
  uint32_t oldest = 1;     // the versions this build reads...
  uint32_t newest = 1;     // ...and the one it writes
  const char* what = "";   // "map", "model", ...: names the format in errors

  size_t header_bytes() const { return magic.size() + static_cast<size_t>(version_bytes); }
  size_t min_bytes() const { return header_bytes() + 4; }
};

// Appends the magic and the newest version to an empty `out`.
void begin(std::string* out, const Envelope& e);
// Appends the CRC-32 of everything in `out`.
void seal(std::string* out);

// Pieces for a stream parser that must decide on a header before the whole
// frame has arrived. `p` points at the envelope's first byte.
bool has_magic(const char* p, const Envelope& e);
uint32_t version_at(const char* p, const Envelope& e);
bool readable_version(uint32_t version, const Envelope& e);
bool checksum_ok(const char* p, size_t total);  // total: envelope bytes, checksum included
// "<what> format version 9 (this build reads version 1)".
std::string version_refusal(uint32_t version, const Envelope& e);

// Checks a whole file's magic, version and checksum. On success `*version` is
// set and the body is bytes [e.header_bytes(), bytes.size() - 4). On failure
// `*error` names the file (`name`) and what is wrong with it.
bool open(std::string_view bytes, const Envelope& e, const std::string& name, uint32_t* version, std::string* error);

}  // namespace segmap::format
