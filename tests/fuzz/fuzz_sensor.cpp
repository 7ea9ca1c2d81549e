// libFuzzer: a sensor description file (segmap sim --sensor FILE).
#include <string>

#include "tools/sim/sensor.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  auto s = segmap::sim::parse_sensor(std::string(reinterpret_cast<const char*>(data), size), "fuzz.toml");
  if (s.ok()) {
    std::string why;
    if (!s->IsValid(&why)) __builtin_trap();  // what parses must be a sensor the renderer takes
  }
  return 0;
}
