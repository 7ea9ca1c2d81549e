// libFuzzer: the TOML configuration, parsed and validated in one place.
#include <string>

#include "core/config/config.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  auto c = segmap::parse_config(std::string(reinterpret_cast<const char*>(data), size), "fuzz.toml");
  if (!c.ok()) (void)c.error().size();
  return 0;
}
