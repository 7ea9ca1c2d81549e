// libFuzzer: the map file (snapshots): a corrupt file is refused and the
// localizer keeps its state.
#include <cstring>
#include <string>

#include "segmap/format/envelope.hpp"
#include "segmap/kernels/model.hpp"

#include "core/pipeline/localizer.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  std::string bytes(reinterpret_cast<const char*>(data), size);
  // Half the inputs get a valid checksum, so that mutations reach the parser
  // behind the CRC (damaged files with a matching CRC: a buggy writer).
  if (size > 4 && (data[0] & 1)) {
    const uint32_t crc = segmap::format::crc32(bytes.data(), size - 4);
    std::memcpy(bytes.data() + size - 4, &crc, 4);
  }
  segmap::Localizer loc{segmap::LocalizerParams{}};
  auto s = loc.deserialize(bytes, "fuzz.segmap");
  if (s.ok()) (void)loc.serialize();
  return 0;
}
