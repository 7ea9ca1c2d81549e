#include "core/io/ros2_messages.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>

#include "core/io/binary_number.hpp"

namespace segmap::io::ros2 {
namespace {

constexpr size_t kEncapsulationBytes = 4;

// XCDR1: primitives aligned to their own size, counted from the end of the
// encapsulation header.
struct Cdr {
  std::string_view bytes;
  size_t pos = kEncapsulationBytes;
  bool swap = false;
  std::string error;  // the first failure, with its offset

  bool fail(const std::string& why) {
    if (error.empty()) error = "byte " + std::to_string(pos) + ": " + why;
    return false;
  }
  bool ok() const { return error.empty(); }
  void align(size_t n) {
    const size_t rel = pos - kEncapsulationBytes;
    pos += (n - rel % n) % n;
  }
  template <typename T>
  T number() {
    T v{};
    if (!ok()) return v;
    align(sizeof(T));
    if (pos > bytes.size() || bytes.size() - pos < sizeof(T)) { fail("message cut short"); return v; }
    unsigned char b[sizeof(T)];
    std::memcpy(b, bytes.data() + pos, sizeof(T));
    if (swap) std::reverse(b, b + sizeof(T));
    std::memcpy(&v, b, sizeof(T));
    pos += sizeof(T);
    return v;
  }
  std::string_view block(uint32_t n) {
    if (!ok()) return {};
    if (pos > bytes.size() || bytes.size() - pos < n) { fail("a sequence of " + std::to_string(n) + " bytes runs past the message's end"); return {}; }
    std::string_view v = bytes.substr(pos, n);
    pos += n;
    return v;
  }
  std::string string() {
    const auto n = number<uint32_t>();
    std::string_view s = block(n);
    if (!s.empty() && s.back() == '\0') s.remove_suffix(1);  // the length counts the terminating NUL
    return std::string(s);
  }
  Header header() {
    Header h;
    const auto sec = number<int32_t>();
    const auto nsec = number<uint32_t>();
    h.stamp = static_cast<double>(sec) + 1e-9 * static_cast<double>(nsec);
    h.frame_id = string();
    return h;
  }
  // geometry_msgs Point/Vector3 then Quaternion (x y z w), as a rigid transform.
  Eigen::Isometry3d pose() {
    Eigen::Vector3d t;
    for (int i = 0; i < 3; ++i) t[i] = number<double>();
    double q[4];
    for (double& v : q) v = number<double>();
    Eigen::Quaterniond quat(q[3], q[0], q[1], q[2]);
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    if (!ok()) return T;
    const double norm = quat.norm();
    if (!t.allFinite() || !std::isfinite(norm)) { fail("a non-finite pose"); return T; }
    if (std::abs(norm - 1.0) > 1e-3) { fail("an orientation quaternion of norm " + std::to_string(norm)); return T; }
    T.linear() = quat.normalized().toRotationMatrix();
    T.translation() = t;
    return T;
  }  // Header, child frame, pose: geometry_msgs/TransformStamped, and how
  // nav_msgs/Odometry begins.
  StampedTransform stamped() {
    StampedTransform t;
    t.header = header();
    t.child_frame_id = string();
    t.parent_T_child = pose();
    return t;
  }
};

Result<Cdr> begin(std::string_view cdr, const char* type) {
  Cdr r;
  r.bytes = cdr;
  if (cdr.size() < kEncapsulationBytes) return Error{std::string(type) + ": " + std::to_string(cdr.size()) + " bytes, no CDR header"};
  // Encapsulation kind (big-endian u16): 0 CDR_BE, 1 CDR_LE, what rmw writes.
  if (cdr[0] != 0 || (cdr[1] != 0 && cdr[1] != 1))
    return Error{std::string(type) + ": encapsulation kind " + std::to_string(static_cast<unsigned char>(cdr[0])) + "." +
                 std::to_string(static_cast<unsigned char>(cdr[1])) + " (this build reads plain CDR, little- or big-endian)"};
  r.swap = cdr[1] == 0;
  return r;
}

template <typename T>
Result<T> finish(const Cdr& r, T value, const char* type) {
  if (!r.ok()) return Error{std::string(type) + ": " + r.error};
  return value;
}

// PointField datatypes.
bool field_kind(uint8_t datatype, char* kind, int* size) {
  static const char kinds[] = {'I', 'U', 'I', 'U', 'I', 'U', 'F', 'F'};
  static const int sizes[] = {1, 1, 2, 2, 4, 4, 4, 8};
  if (datatype < 1 || datatype > 8) return false;
  *kind = kinds[datatype - 1];
  *size = sizes[datatype - 1];
  return true;
}

struct Field {
  uint32_t offset = 0;
  char kind = 0;
  int size = 0;
  bool present = false;
};

}  // namespace

Result<Scan> decode_point_cloud2(std::string_view cdr) {
  auto begun = begin(cdr, kPointCloud2);
  if (!begun) return Error{begun.error()};
  Cdr& r = *begun;
  Scan scan;
  scan.header = r.header();
  const auto height = r.number<uint32_t>();
  const auto width = r.number<uint32_t>();
  const auto nfields = r.number<uint32_t>();
  Field x, y, z, intensity;
  for (uint32_t i = 0; i < nfields && r.ok(); ++i) {
    const std::string name = r.string();
    Field f;
    f.offset = r.number<uint32_t>();
    const auto datatype = r.number<uint8_t>();
    const auto count = r.number<uint32_t>();
    if (!r.ok()) break;
    Field* slot = name == "x" ? &x : name == "y" ? &y : name == "z" ? &z : name == "intensity" ? &intensity : nullptr;
    if (!slot) continue;
    if (!field_kind(datatype, &f.kind, &f.size)) { r.fail("field '" + name + "' of datatype " + std::to_string(datatype)); break; }
    if (count != 1) { r.fail("field '" + name + "' of count " + std::to_string(count) + " (expected 1)"); break; }
    if (slot != &intensity && f.kind != 'F') { r.fail("field '" + name + "' is not float32 or float64"); break; }
    f.present = true;
    *slot = f;
  }
  const bool big_endian = r.number<uint8_t>() != 0;
  const auto point_step = r.number<uint32_t>();
  const auto row_step = r.number<uint32_t>();
  const auto data_size = r.number<uint32_t>();
  const std::string_view data = r.block(data_size);
  if (!r.ok()) return finish(r, std::move(scan), kPointCloud2);
  if (!x.present || !y.present || !z.present) return Error{std::string(kPointCloud2) + ": no x, y and z fields"};
  for (const Field* f : {&x, &y, &z, &intensity})
    if (f->present && f->offset + static_cast<uint32_t>(f->size) > point_step)
      return Error{std::string(kPointCloud2) + ": a field at offset " + std::to_string(f->offset) +
                   " lies outside the point step of " + std::to_string(point_step)};
  if (point_step == 0 && static_cast<uint64_t>(width) * height > 0)
    return Error{std::string(kPointCloud2) + ": a point step of 0 bytes"};
  if (static_cast<uint64_t>(point_step) * width > row_step || static_cast<uint64_t>(row_step) * height > data.size())
    return Error{std::string(kPointCloud2) + ": " + std::to_string(height) + " rows of " + std::to_string(width) +
                 " points (point step " + std::to_string(point_step) + ", row step " + std::to_string(row_step) +
                 ") do not fit its " + std::to_string(data.size()) + " bytes of data"};
  scan.cloud.reserve(static_cast<size_t>(width) * height);
  for (uint32_t row = 0; row < height; ++row) {
    for (uint32_t col = 0; col < width; ++col) {
      const char* p = data.data() + static_cast<size_t>(row) * row_step + static_cast<size_t>(col) * point_step;
      const double px = load_number(p + x.offset, x.kind, x.size, big_endian);
      const double py = load_number(p + y.offset, y.kind, y.size, big_endian);
      const double pz = load_number(p + z.offset, z.kind, z.size, big_endian);
      if (!std::isfinite(px) || !std::isfinite(py) || !std::isfinite(pz)) {
        ++scan.dropped;
        continue;
      }
      const double pi = intensity.present ? load_number(p + intensity.offset, intensity.kind, intensity.size, big_endian) : 0.0;
      scan.cloud.push_back(static_cast<float>(px), static_cast<float>(py), static_cast<float>(pz),
                           std::isfinite(pi) ? static_cast<float>(pi) : 0.f);
    }
  }
  return scan;
}

Result<Header> decode_header(std::string_view cdr) {
  auto begun = begin(cdr, "std_msgs/msg/Header");
  if (!begun) return Error{begun.error()};
  Cdr& r = *begun;
  Header h = r.header();
  return finish(r, std::move(h), "std_msgs/msg/Header");
}

Result<StampedTransform> decode_odometry(std::string_view cdr) {
  auto begun = begin(cdr, kOdometry);
  if (!begun) return Error{begun.error()};
  Cdr& r = *begun;
  StampedTransform t = r.stamped();
  return finish(r, std::move(t), kOdometry);
}

Result<std::vector<StampedTransform>> decode_tf_message(std::string_view cdr) {
  auto begun = begin(cdr, kTFMessage);
  if (!begun) return Error{begun.error()};
  Cdr& r = *begun;
  std::vector<StampedTransform> out;
  const auto n = r.number<uint32_t>();
  if (n > cdr.size()) return Error{std::string(kTFMessage) + ": " + std::to_string(n) + " transforms in " + std::to_string(cdr.size()) + " bytes"};
  for (uint32_t i = 0; i < n && r.ok(); ++i) out.push_back(r.stamped());
  return finish(r, std::move(out), kTFMessage);
}

}  // namespace segmap::io::ros2
