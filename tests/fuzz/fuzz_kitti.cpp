// libFuzzer: KITTI .bin scans, SemanticKITTI .label files and poses files
// (the label and poses readers take paths: the input goes through a file).
#include <unistd.h>

#include <cstdio>
#include <string>

#include "core/common/files.hpp"
#include "core/io/kitti.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string bytes(reinterpret_cast<const char*>(data), size);
  auto scan = segmap::io::parse_kitti_bin(bytes, "fuzz.bin");
  static const std::string dir = [] {
    char tmpl[] = "/tmp/segmap_fuzz_kitti_XXXXXX";
    return std::string(mkdtemp(tmpl));
  }();
  const std::string path = dir + "/input";
  if (!segmap::write_file_atomically(path, bytes, false)) return 0;
  // Odd sizes are refused; an expected point count from the .bin when it parsed.
  (void)segmap::io::read_semantic_kitti_labels(path, scan.ok() ? scan->size() : size / 4);
  (void)segmap::io::read_kitti_poses(path);
  (void)segmap::io::read_kitti_times(path);
  (void)segmap::io::read_kitti_calib(path);
  return 0;
}
