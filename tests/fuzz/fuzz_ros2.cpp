// libFuzzer: the ROS 2 message decoders (CDR PointCloud2, Odometry,
// TFMessage) must refuse malformed messages with an error, never crash, hang
// or over-allocate. The first byte picks the message type.
#include <string_view>

#include "core/io/ros2_messages.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace segmap::io::ros2;
  if (size == 0) return 0;
  const std::string_view cdr(reinterpret_cast<const char*>(data) + 1, size - 1);
  switch (data[0] % 3) {
    case 0: {
      auto s = decode_point_cloud2(cdr);
      if (s.ok()) (void)s->cloud.size();
      break;
    }
    case 1: (void)decode_odometry(cdr).ok(); break;
    default: (void)decode_tf_message(cdr).ok(); break;
  }
  return 0;
}
