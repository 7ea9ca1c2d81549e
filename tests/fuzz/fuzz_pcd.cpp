// libFuzzer: the PCD reader must refuse anything malformed with an error,
// never crash, hang or over-allocate.
#include <string>

#include "core/io/pcd.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  auto r = segmap::io::parse_pcd(std::string(reinterpret_cast<const char*>(data), size), "fuzz.pcd");
  if (r.ok()) (void)r->size();
  return 0;
}
