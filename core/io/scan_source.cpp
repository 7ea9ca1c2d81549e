#include "core/io/scan_source.hpp"

#include <algorithm>
#include <filesystem>

#include "core/io/kitti.hpp"
#include "core/io/pcd.hpp"
#include "core/io/ply_scan.hpp"

namespace segmap::io {

Result<PointCloud> load_scan(const std::string& path) {
  const std::string ext = std::filesystem::path(path).extension().string();
  if (ext == ".pcd") return read_pcd(path);
  if (ext == ".bin") return read_kitti_bin(path);
  if (ext == ".ply") return read_ply_scan(path);
  return Error{path + ": unknown scan format (expected .pcd, .ply or KITTI .bin)"};
}

Result<ScanSource> open_scan_source(const std::vector<std::string>& inputs) {
  namespace fs = std::filesystem;
  ScanSource src;
  if (inputs.empty()) return Error{"no input scans given"};
  if (inputs.size() == 1 && fs::is_directory(inputs[0])) {
    const std::string& dir = inputs[0];
    if (fs::is_directory(fs::path(dir) / "velodyne")) {
      auto seq = open_kitti_sequence(dir);
      if (!seq) return Error{seq.error()};
      src.files = seq->scan_files;
      src.label_files = seq->label_files;
      const size_t n = src.files.size();
      if (!seq->poses.empty()) src.poses.assign(seq->poses.begin(), seq->poses.begin() + n);
      if (!seq->times.empty()) src.times.assign(seq->times.begin(), seq->times.begin() + n);
      return src;
    }
    for (const auto& e : fs::directory_iterator(dir)) {
      const auto ext = e.path().extension();
      if (ext == ".pcd" || ext == ".bin" || ext == ".ply") src.files.push_back(e.path().string());
    }
    std::sort(src.files.begin(), src.files.end());
    if (src.files.empty()) return Error{dir + ": holds no velodyne/ folder and no .pcd, .ply or .bin scans"};
    return src;
  }
  for (const auto& f : inputs) {
    if (!fs::is_regular_file(f)) return Error{f + ": no such scan file"};
    src.files.push_back(f);
  }
  return src;
}

Result<std::vector<PointCloud>> load_scans(const std::vector<std::string>& inputs) {
  auto src = open_scan_source(inputs);
  if (!src) return Error{src.error()};
  std::vector<PointCloud> scans;
  for (const auto& f : src->files) {
    auto s = load_scan(f);
    if (!s) return Error{s.error()};
    scans.push_back(std::move(*s));
  }
  return scans;
}

}  // namespace segmap::io
