// libFuzzer: the descriptor model file.
#include <cstring>
#include <string>

#include "segmap/format/envelope.hpp"
#include "segmap/kernels/model.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  std::string bytes(reinterpret_cast<const char*>(data), size);
  // Half the inputs get a valid checksum, so that mutations reach the layer
  // table and shape checks behind the CRC.
  if (size > 4 && (data[size / 2] & 1)) {
    const uint32_t crc = segmap::format::crc32(bytes.data(), size - 4);
    std::memcpy(bytes.data() + size - 4, &crc, 4);
  }
  segmap::kernels::Model m;
  std::string error;
  if (segmap::kernels::parse_model(bytes, "fuzz.segmapnn", &m, &error)) (void)segmap::kernels::validate(m, &error);
  return 0;
}
