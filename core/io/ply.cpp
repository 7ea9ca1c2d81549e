#include "core/io/ply.hpp"

#include <charconv>
#include <cstring>
#include <sstream>

#include "core/common/files.hpp"

namespace segmap::io {

Status write_ply(const std::string& path, const PlyPoints& pts) {
  const size_t n = pts.positions.size();
  if (!pts.colours.empty() && pts.colours.size() != n) return Error{path + ": colour count differs from point count"};
  if (!pts.labels.empty() && pts.labels.size() != n) return Error{path + ": label count differs from point count"};
  std::string out = "ply\nformat binary_little_endian 1.0\nelement vertex " + std::to_string(n) +
                    "\nproperty float x\nproperty float y\nproperty float z\n";
  if (!pts.colours.empty()) out += "property uchar red\nproperty uchar green\nproperty uchar blue\n";
  if (!pts.labels.empty()) out += "property uint label\n";
  out += "end_header\n";
  const size_t record = 12 + (pts.colours.empty() ? 0 : 3) + (pts.labels.empty() ? 0 : 4);
  const size_t header = out.size();
  out.resize(header + record * n);
  char* p = out.data() + header;
  for (size_t i = 0; i < n; ++i) {
    std::memcpy(p, pts.positions[i].data(), 12); p += 12;
    if (!pts.colours.empty()) { std::memcpy(p, pts.colours[i].data(), 3); p += 3; }
    if (!pts.labels.empty()) { std::memcpy(p, &pts.labels[i], 4); p += 4; }
  }
  return write_file_atomically(path, out);
}

Result<PlyPoints> read_ply(const std::string& path) {
  auto bytes = read_file(path);
  if (!bytes) return Error{bytes.error()};
  const size_t end = bytes->find("end_header\n");
  if (bytes->rfind("ply\n", 0) != 0 || end == std::string::npos) return Error{path + ": not a PLY file"};
  std::istringstream header(bytes->substr(0, end));
  std::string line;
  size_t n = 0;
  bool colours = false, labels = false, binary = false;
  std::vector<std::string> props;
  while (std::getline(header, line)) {
    std::istringstream l(line);
    std::string a, b, c;
    l >> a >> b >> c;
    if (a == "format") binary = (b == "binary_little_endian");
    if (a == "element" && b == "vertex") {
      auto [q, ec] = std::from_chars(c.data(), c.data() + c.size(), n);
      if (ec != std::errc() || q != c.data() + c.size()) return Error{path + ": vertex count '" + c + "' is not a number"};
    }
    if (a == "property") props.push_back(b + " " + c);
  }
  if (!binary) return Error{path + ": only binary_little_endian PLY is read"};
  const std::vector<std::string> xyz = {"float x", "float y", "float z"};
  if (props.size() < 3 || !std::equal(xyz.begin(), xyz.end(), props.begin()))
    return Error{path + ": vertex must start with float x, y, z"};
  size_t k = 3;
  if (k + 2 < props.size() && props[k] == "uchar red") { colours = true; k += 3; }
  if (k < props.size() && props[k] == "uint label") { labels = true; ++k; }
  if (k != props.size()) return Error{path + ": unsupported vertex property '" + props[k] + "'"};
  const size_t record = 12 + (colours ? 3 : 0) + (labels ? 4 : 0);
  const size_t data = end + std::strlen("end_header\n");
  // The count is checked by division first: a huge one would wrap the product.
  if (n > (bytes->size() - data) / record || bytes->size() != data + record * n)
    return Error{path + ": header declares " + std::to_string(n) + " vertices (" + std::to_string(record * n) +
                 " bytes from offset " + std::to_string(data) + ") but the file has " + std::to_string(bytes->size()) +
                 " bytes"};
  PlyPoints pts;
  const char* p = bytes->data() + data;
  for (size_t i = 0; i < n; ++i) {
    Eigen::Vector3f v;
    std::memcpy(v.data(), p, 12); p += 12;
    pts.positions.push_back(v);
    if (colours) { std::array<uint8_t, 3> c; std::memcpy(c.data(), p, 3); p += 3; pts.colours.push_back(c); }
    if (labels) { uint32_t lab; std::memcpy(&lab, p, 4); p += 4; pts.labels.push_back(lab); }
  }
  return pts;
}

std::array<uint8_t, 3> colour_for_id(uint64_t id) {
  uint64_t h = id * 0x9E3779B97F4A7C15ULL;
  h ^= h >> 29;
  // Keep every channel away from black so points stay visible on dark backgrounds.
  return {static_cast<uint8_t>(64 + (h & 0xBF)), static_cast<uint8_t>(64 + ((h >> 8) & 0xBF)),
          static_cast<uint8_t>(64 + ((h >> 16) & 0xBF))};
}

}  // namespace segmap::io
