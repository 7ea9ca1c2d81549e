#include "dds/wire.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>

#include <dds/ddsi/ddsi_cdrstream.h>

namespace segmap::wire {
namespace {

segmap_wire_Vec3 vec(const Eigen::Vector3f& v) { return {v.x(), v.y(), v.z()}; }
Eigen::Vector3f vec(const segmap_wire_Vec3& v) { return {v.x, v.y, v.z}; }

template <typename Seq, typename T>
Seq borrow(std::vector<T>& v) {
  Seq s{};
  s._maximum = s._length = static_cast<uint32_t>(v.size());
  s._buffer = v.empty() ? nullptr : v.data();
  s._release = false;  // ours: dds must not free it
  return s;
}

// Symmetric int8: the largest magnitude at 127; returns the scale (value = q * scale).
float quantize(const std::vector<float>& v, std::vector<uint8_t>* q) {
  float peak = 0;
  for (float d : v) peak = std::max(peak, std::abs(d));
  const float scale = peak > 0 ? peak / 127.f : 1.f;
  q->resize(v.size());
  for (size_t k = 0; k < v.size(); ++k)
    (*q)[k] = static_cast<uint8_t>(static_cast<int8_t>(std::lround(std::clamp(v[k] / scale, -127.f, 127.f))));
  return scale;
}

std::vector<float> dequantize(const dds_sequence_octet& q, float scale) {
  std::vector<float> v(q._length);
  for (uint32_t k = 0; k < q._length; ++k) v[k] = static_cast<float>(static_cast<int8_t>(q._buffer[k])) * scale;
  return v;
}

bool finite(const segmap_wire_Vec3& v) { return std::isfinite(v.x) && std::isfinite(v.y) && std::isfinite(v.z); }

template <typename Seq>
bool all_finite(const Seq& s) {
  for (uint32_t i = 0; i < s._length; ++i)
    if (!std::isfinite(s._buffer[i])) return false;
  return true;
}

}  // namespace

Status to_wire(const SegmentBatch& batch, const std::string& robot_name, uint64_t seq, const DescriptorIdentity& identity,
               const WireOptions& options, OutgoingBatch* out) {
  if (robot_name.empty() || robot_name.size() > kMaxRobotName)
    return Error{"robot name '" + robot_name + "' does not fit the wire (1 to 64 characters)"};
  OutgoingBatch& o = *out;
  const SegmentId base = segment_id_base(batch.robot);
  o.views_.assign(batch.described.size(), segmap_wire_View{});
  o.floats_.assign(2 * batch.described.size(), {});
  o.bytes_.assign(2 * batch.described.size(), {});
  o.samples_.assign(batch.described.size(), {});
  for (size_t i = 0; i < batch.described.size(); ++i) {
    const SegmentObservation& s = batch.described[i];
    segmap_wire_View& v = o.views_[i];
    v.id = s.id - base;
    v.centroid = vec(s.centroid);
    if (options.int8_descriptors) {
      v.descriptor_scale = quantize(s.descriptor, &o.bytes_[2 * i]);
      v.descriptor_int8 = borrow<dds_sequence_octet>(o.bytes_[2 * i]);
      v.aligned_scale = quantize(s.aligned_descriptor, &o.bytes_[2 * i + 1]);
      v.aligned_descriptor_int8 = borrow<dds_sequence_octet>(o.bytes_[2 * i + 1]);
    } else {
      o.floats_[2 * i] = s.descriptor;
      v.descriptor = borrow<dds_sequence_float>(o.floats_[2 * i]);
      o.floats_[2 * i + 1] = s.aligned_descriptor;
      v.aligned_descriptor = borrow<dds_sequence_float>(o.floats_[2 * i + 1]);
    }
    v.semantic = s.semantic;
    v.points = static_cast<uint32_t>(std::min<size_t>(s.points, UINT32_MAX));
    if (options.samples) {
      auto& p = o.samples_[i];
      p.reserve(s.sample.size());
      for (const auto& q : s.sample) p.push_back(vec(q));
      v.sample = borrow<dds_sequence_segmap_wire_Vec3>(p);
    }
    const Alignment& a = s.alignment;
    v.alignment = {a.angle, vec(a.min_corner), vec(a.scale), vec(a.fit), vec(a.centre_shift)};
  }
  o.merges_.clear();
  for (const auto& m : batch.merges) o.merges_.push_back({m.before - base, m.after - base});
  o.retired_.clear();
  for (SegmentId id : batch.retired) o.retired_.push_back(id - base);

  segmap_wire_SegmentBatch& m = o.msg_;
  m = segmap_wire_SegmentBatch{};
  std::memcpy(m.robot, robot_name.c_str(), robot_name.size() + 1);
  m.seq = seq;
  m.follows = seq > 0 ? seq - 1 : 0;
  m.sent_unix_ns = std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::system_clock::now().time_since_epoch()).count();
  m.version = segmap_wire_kBatchVersion;
  std::snprintf(m.method, sizeof m.method, "%s", identity.method.c_str());
  m.model_crc = identity.model_crc;
  m.descriptor_size = static_cast<uint16_t>(identity.size);
  m.turns = static_cast<uint16_t>(identity.turns);
  m.time = batch.time;
  pose_to_wire(batch.odometry, m.odometry);
  m.described = borrow<dds_sequence_segmap_wire_View>(o.views_);
  m.merges = borrow<dds_sequence_segmap_wire_Merge>(o.merges_);
  m.retired = borrow<dds_sequence_long_long>(o.retired_);
  return Status::Ok();
}

Status end_of_stream(const std::string& robot_name, uint64_t seq, const DescriptorIdentity& identity, OutgoingBatch* out) {
  auto s = to_wire(SegmentBatch{}, robot_name, seq, identity, {}, out);
  out->msg_.end_of_stream = true;
  return s;
}

Status to_wire(const BatchRecord& r, const std::string& robot_name, const DescriptorIdentity& identity,
               const WireOptions& options, OutgoingBatch* out) {
  auto s = r.end_of_stream ? end_of_stream(robot_name, r.seq, identity, out)
                           : to_wire(r.batch, robot_name, r.seq, identity, options, out);
  out->msg_.follows = r.follows;
  return s;
}

size_t cdr_bytes(const segmap_wire_SegmentBatch& m) {
  dds_ostream_t os;
  dds_ostream_init(&os, 0, 1);  // XCDR version 1: final types, as the writer sends them
  dds_stream_write(&os, reinterpret_cast<const char*>(&m), segmap_wire_SegmentBatch_desc.m_ops);
  const size_t n = os.m_index;
  dds_ostream_fini(&os);
  return n;
}

void pose_to_wire(const Eigen::Isometry3d& T, double out[12]) {
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 4; ++c) out[r * 4 + c] = T.matrix()(r, c);
}

Eigen::Isometry3d pose_from_wire(const double in[12]) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 4; ++c) T.matrix()(r, c) = in[r * 4 + c];
  return T;
}

DescriptorIdentity identity_of(const segmap_wire_SegmentBatch& m) {
  DescriptorIdentity id;
  id.method.assign(m.method, strnlen(m.method, sizeof m.method));
  id.model_crc = m.model_crc;
  id.size = m.descriptor_size;
  id.turns = m.turns;
  return id;
}

Status from_wire(const segmap_wire_SegmentBatch& m, int robot, SegmentBatch* out) {
  const std::string name = "robot '" + std::string(m.robot, strnlen(m.robot, sizeof m.robot)) + "' batch " + std::to_string(m.seq);
  auto refuse = [&](const std::string& why) { return Error{name + ": " + why}; };
  if (m.version != segmap_wire_kBatchVersion)
    return refuse("wire version " + std::to_string(m.version) + "; this build reads version " +
                  std::to_string(segmap_wire_kBatchVersion));
  if (m.descriptor_size == 0 || m.descriptor_size > kMaxDescriptor)
    return refuse("descriptor size " + std::to_string(m.descriptor_size) + " outside 1.." + std::to_string(kMaxDescriptor));
  if (m.described._length > kMaxViews || m.merges._length > kMaxEvents || m.retired._length > kMaxEvents)
    return refuse("more views, merges or retirements than a batch holds");
  if (!std::isfinite(m.time)) return refuse("time is not finite");
  if (m.seq == 0 || m.follows >= m.seq)
    return refuse("follows " + std::to_string(m.follows) + ": not a batch before it");
  if (m.end_of_stream && (m.described._length || m.merges._length || m.retired._length))
    return refuse("an end of stream carries no views, merges or retirements");
  constexpr SegmentId kIdRange = SegmentId{1} << kSegmentIdRobotShift;
  auto id_ok = [&](SegmentId id) { return id >= 0 && id < kIdRange; };
  for (uint32_t i = 0; i < m.merges._length; ++i)
    if (!id_ok(m.merges._buffer[i].before) || !id_ok(m.merges._buffer[i].after)) return refuse("a merge's id is outside 0..2^40");
  for (uint32_t i = 0; i < m.retired._length; ++i)
    if (!id_ok(m.retired._buffer[i])) return refuse("a retired id is outside 0..2^40");
  const Eigen::Matrix4d T = pose_from_wire(m.odometry).matrix();
  const Eigen::Matrix3d R = T.topLeftCorner<3, 3>();
  if (!T.allFinite() || (R * R.transpose() - Eigen::Matrix3d::Identity()).norm() > 1e-3 || R.determinant() < 0)
    return refuse("odometry pose is not a rigid transform (or not finite)");
  const size_t size = m.descriptor_size;
  for (uint32_t i = 0; i < m.described._length; ++i) {
    const segmap_wire_View& v = m.described._buffer[i];
    const std::string view = "view " + std::to_string(i) + " (segment " + std::to_string(v.id) + ")";
    if (!id_ok(v.id)) return refuse(view + ": id outside 0..2^40");
    const bool as_float = v.descriptor._length > 0, as_int8 = v.descriptor_int8._length > 0;
    if (as_float == as_int8) return refuse(view + ": needs its descriptor as float or as int8, one of the two");
    if ((as_float ? v.descriptor._length : v.descriptor_int8._length) != size)
      return refuse(view + ": descriptor of " + std::to_string(as_float ? v.descriptor._length : v.descriptor_int8._length) +
                    " values; the batch's are " + std::to_string(size));
    if (v.aligned_descriptor._length != 0 && v.aligned_descriptor_int8._length != 0)
      return refuse(view + ": aligned descriptor as float and as int8");
    const uint32_t aligned = v.aligned_descriptor._length + v.aligned_descriptor_int8._length;
    if (aligned != 0 && aligned != size) return refuse(view + ": aligned descriptor of " + std::to_string(aligned) + " values");
    if (v.sample._length > kMaxSample) return refuse(view + ": sample of more than " + std::to_string(kMaxSample) + " points");
    const auto& a = v.alignment;
    bool ok = finite(v.centroid) && all_finite(v.descriptor) && all_finite(v.aligned_descriptor) &&
              std::isfinite(v.descriptor_scale) && std::isfinite(v.aligned_scale) && std::isfinite(a.angle) && finite(a.min_corner) && finite(a.scale) &&
              finite(a.fit) && finite(a.centre_shift);
    for (uint32_t k = 0; ok && k < v.sample._length; ++k) ok = finite(v.sample._buffer[k]);
    if (!ok) return refuse(view + ": a value is not finite");
  }

  const SegmentId base = segment_id_base(robot);
  SegmentBatch b;
  b.robot = robot;
  b.time = m.time;
  b.odometry.matrix() = T;
  b.described.resize(m.described._length);
  for (uint32_t i = 0; i < m.described._length; ++i) {
    const segmap_wire_View& v = m.described._buffer[i];
    SegmentObservation& s = b.described[i];
    s.id = base + v.id;
    s.centroid = vec(v.centroid);
    s.descriptor = v.descriptor._length > 0 ? std::vector<float>(v.descriptor._buffer, v.descriptor._buffer + v.descriptor._length)
                                            : dequantize(v.descriptor_int8, v.descriptor_scale);
    s.aligned_descriptor = v.aligned_descriptor_int8._length > 0
                               ? dequantize(v.aligned_descriptor_int8, v.aligned_scale)
                               : std::vector<float>(v.aligned_descriptor._buffer, v.aligned_descriptor._buffer + v.aligned_descriptor._length);
    s.semantic = v.semantic;
    s.points = v.points;
    s.sample.reserve(v.sample._length);
    for (uint32_t k = 0; k < v.sample._length; ++k) s.sample.push_back(vec(v.sample._buffer[k]));
    const auto& a = v.alignment;
    s.alignment = {a.angle, vec(a.min_corner), vec(a.scale), vec(a.fit), vec(a.centre_shift)};
  }
  for (uint32_t i = 0; i < m.merges._length; ++i)
    b.merges.push_back({base + m.merges._buffer[i].before, base + m.merges._buffer[i].after});
  for (uint32_t i = 0; i < m.retired._length; ++i) b.retired.push_back(base + m.retired._buffer[i]);
  *out = std::move(b);
  return Status::Ok();
}

}  // namespace segmap::wire
