// libFuzzer: an MCAP recording and the ROS 2 messages in it (io/mcap,
// io/ros2_messages) must be refused with an error when malformed, never
// crash, hang or over-allocate. The input is a file (the reader works on
// descriptors, so that recordings larger than memory replay): a memfd.
#include <sys/mman.h>
#include <unistd.h>

#include <string>

#include "core/io/mcap.hpp"
#include "core/io/ros2_messages.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace segmap::io;
  const int fd = ::memfd_create("fuzz.mcap", MFD_CLOEXEC);
  if (fd < 0) return 0;
  if (::write(fd, data, size) == static_cast<ssize_t>(size)) {
    auto file = mcap::open("/proc/self/fd/" + std::to_string(fd));
    if (file.ok()) {
      for (const auto& m : file->messages) {
        auto bytes = mcap::read_message(*file, m);
        if (!bytes.ok()) continue;
        const std::string schema = file->schema_of(m.channel);
        if (schema == ros2::kPointCloud2) (void)ros2::decode_point_cloud2(*bytes).ok();
        else if (schema == ros2::kOdometry) (void)ros2::decode_odometry(*bytes).ok();
        else if (schema == ros2::kTFMessage) (void)ros2::decode_tf_message(*bytes).ok();
      }
    }
  }
  ::close(fd);
  return 0;
}
