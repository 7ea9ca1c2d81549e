// libFuzzer: the PLY scan reader must refuse anything malformed with an
// error, never crash, hang or over-allocate.
#include <string>

#include "core/io/ply_scan.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  auto r = segmap::io::parse_ply_scan(std::string(reinterpret_cast<const char*>(data), size), "fuzz.ply");
  if (r.ok()) (void)r->size();
  return 0;
}
