#include "core/io/kitti.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <sstream>

#include "core/common/files.hpp"
#include "core/io/text_lines.hpp"

namespace segmap::io {

Result<PointCloud> read_kitti_bin(const std::string& path) {
  auto bytes = read_file(path);
  if (!bytes) return Error{bytes.error()};
  return parse_kitti_bin(*bytes, path);
}

Result<PointCloud> parse_kitti_bin(const std::string& bytes, const std::string& name) {
  constexpr size_t kRecord = 16;
  if (bytes.size() % kRecord != 0)
    return Error{name + ": size " + std::to_string(bytes.size()) + " is not a multiple of 16 bytes " +
                 "(float32 x y z reflectance): truncated or misaligned record at offset " +
                 std::to_string(bytes.size() - bytes.size() % kRecord)};
  const size_t n = bytes.size() / kRecord;
  PointCloud cloud;
  cloud.reserve(n);
  for (size_t k = 0; k < n; ++k) {
    float v[4];
    std::memcpy(v, bytes.data() + k * kRecord, kRecord);
    if (!std::isfinite(v[0]) || !std::isfinite(v[1]) || !std::isfinite(v[2]) || !std::isfinite(v[3]))
      return Error{name + ": non-finite point " + std::to_string(k) + " at offset " + std::to_string(k * kRecord)};
    cloud.push_back(v[0], v[1], v[2], v[3]);
  }
  return cloud;
}

Result<std::vector<uint32_t>> read_semantic_kitti_labels(const std::string& path, size_t expected_points) {
  auto bytes = read_file(path);
  if (!bytes) return Error{bytes.error()};
  if (bytes->size() % 4 != 0)
    return Error{path + ": size " + std::to_string(bytes->size()) +
                 " is not a multiple of 4 bytes (uint32 labels): truncated record at offset " +
                 std::to_string(bytes->size() - bytes->size() % 4)};
  const size_t n = bytes->size() / 4;
  if (n != expected_points)
    return Error{path + ": holds " + std::to_string(n) + " labels but the scan has " +
                 std::to_string(expected_points) + " points"};
  std::vector<uint32_t> labels(n);
  if (n > 0) std::memcpy(labels.data(), bytes->data(), n * 4);  // an empty vector's data() may be null
  return labels;
}

Result<std::vector<Eigen::Isometry3d>> read_kitti_poses(const std::string& path) {
  auto lines = read_number_lines(path);
  if (!lines) return Error{lines.error()};
  std::vector<Eigen::Isometry3d> poses;
  poses.reserve(lines->size());
  for (const auto& l : *lines) {
    if (l.values.size() != 12)
      return Error{path + ":" + std::to_string(l.line) + ": " + std::to_string(l.values.size()) +
                   " numbers where a 3x4 pose needs 12"};
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 4; ++c) T.matrix()(r, c) = l.values[r * 4 + c];
    const double orth = (T.linear().transpose() * T.linear() - Eigen::Matrix3d::Identity()).norm();
    if (orth > 1e-3)
      return Error{path + ":" + std::to_string(l.line) + ": rotation is not orthonormal (|R^T R - I| = " +
                   std::to_string(orth) + ")"};
    poses.push_back(T);
  }
  return poses;
}

Result<std::vector<double>> read_kitti_times(const std::string& path) {
  auto lines = read_number_lines(path);
  if (!lines) return Error{lines.error()};
  std::vector<double> times;
  for (const auto& l : *lines) {
    if (l.values.size() != 1)
      return Error{path + ":" + std::to_string(l.line) + ": expected one time stamp, got " +
                   std::to_string(l.values.size()) + " numbers"};
    if (!times.empty() && l.values[0] < times.back())
      return Error{path + ":" + std::to_string(l.line) + ": time stamps go backwards"};
    times.push_back(l.values[0]);
  }
  return times;
}

Result<std::map<std::string, std::vector<double>>> read_kitti_calib(const std::string& path) {
  auto bytes = read_file(path);
  if (!bytes) return Error{bytes.error()};
  std::map<std::string, std::vector<double>> calib;
  std::istringstream in(*bytes);
  std::string line;
  int line_no = 0;
  while (std::getline(in, line)) {
    ++line_no;
    if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
    const size_t colon = line.find(':');
    if (colon == std::string::npos)
      return Error{path + ":" + std::to_string(line_no) + ": expected 'key: values'"};
    const std::string key = line.substr(0, colon);
    auto values = parse_numbers(line.substr(colon + 1));
    if (!values) return Error{path + ":" + std::to_string(line_no) + ": " + key + ": " + values.error()};
    calib[key] = std::move(*values);
  }
  return calib;
}

Result<Eigen::Isometry3d> calib_transform(const std::map<std::string, std::vector<double>>& calib,
                                          const std::string& key, const std::string& file) {
  auto it = calib.find(key);
  if (it == calib.end()) return Error{file + ": no '" + key + "' entry"};
  if (it->second.size() != 12)
    return Error{file + ": " + key + " has " + std::to_string(it->second.size()) + " numbers, a 3x4 needs 12"};
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 4; ++c) T.matrix()(r, c) = it->second[r * 4 + c];
  return T;
}

Result<KittiSequence> open_kitti_sequence(const std::string& dir, bool partial_labels) {
  namespace fs = std::filesystem;
  KittiSequence seq;
  seq.dir = dir;
  const fs::path velo = fs::path(dir) / "velodyne";
  std::error_code ec;
  if (!fs::is_directory(velo, ec)) return Error{dir + ": no velodyne/ folder (KITTI odometry layout expected)"};
  for (const auto& e : fs::directory_iterator(velo, ec))
    if (e.path().extension() == ".bin") seq.scan_files.push_back(e.path().string());
  std::sort(seq.scan_files.begin(), seq.scan_files.end());
  if (seq.scan_files.empty()) return Error{velo.string() + ": no .bin scans"};

  const fs::path labels = fs::path(dir) / "labels";
  if (fs::is_directory(labels, ec)) {
    for (const auto& s : seq.scan_files) {
      const fs::path l = labels / (fs::path(s).stem().string() + ".label");
      const bool present = fs::exists(l);
      if (!present && !partial_labels)
        return Error{l.string() + ": missing (labels/ holds labels for some scans only)"};
      seq.label_files.push_back(present ? l.string() : std::string());
    }
  }
  const auto file = [&](const char* name) { return (fs::path(dir) / name).string(); };
  if (fs::exists(file("times.txt"))) {
    auto t = read_kitti_times(file("times.txt"));
    if (!t) return Error{t.error()};
    if (t->size() < seq.scan_files.size())
      return Error{file("times.txt") + ": " + std::to_string(t->size()) + " time stamps for " +
                   std::to_string(seq.scan_files.size()) + " scans"};
    seq.times = std::move(*t);
  }
  Eigen::Isometry3d Tr = Eigen::Isometry3d::Identity();
  if (fs::exists(file("calib.txt"))) {
    auto c = read_kitti_calib(file("calib.txt"));
    if (!c) return Error{c.error()};
    if (c->count("Tr")) {
      auto t = calib_transform(*c, "Tr", file("calib.txt"));
      if (!t) return Error{t.error()};
      Tr = *t;
    }
  }
  const Eigen::Isometry3d Tr_inv = Tr.inverse();
  for (const auto& [name, out] : {std::pair{"poses.txt", &seq.poses}, std::pair{"odometry.txt", &seq.odometry}}) {
    if (!fs::exists(file(name))) continue;
    auto p = read_kitti_poses(file(name));
    if (!p) return Error{p.error()};
    if (p->size() < seq.scan_files.size())
      return Error{file(name) + ": " + std::to_string(p->size()) + " poses for " +
                   std::to_string(seq.scan_files.size()) + " scans"};
    for (auto& T : *p) T = Tr_inv * T * Tr;
    *out = std::move(*p);
  }
  return seq;
}

}  // namespace segmap::io
