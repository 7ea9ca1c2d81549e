// libFuzzer: the socket frame parser, fed in pieces of every size the input
// chooses (its first byte), as bytes arrive from a socket.
#include <algorithm>
#include <string>
#include <vector>

#include "daemon/frame.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size == 0) return 0;
  const size_t piece = 1 + data[0] % 97;
  segmap::daemon::FrameParser parser(100000);
  std::vector<segmap::daemon::Frame> frames;
  for (size_t i = 1; i < size; i += piece)
    parser.feed(reinterpret_cast<const char*>(data) + i, std::min(piece, size - i), &frames);
  for (const auto& f : frames)
    if (f.points.size() > 100000) __builtin_trap();  // the limit must hold
  return 0;
}
