#include "daemon/frame.hpp"

#include <cmath>
#include <cstring>

#include "core/common/binary.hpp"

namespace segmap::daemon {

std::string encode_frame(const Frame& f, bool with_intensity) {
  const size_t n = f.points.size(), per_point = with_intensity ? 16 : 12;
  ByteWriter w;
  w.str().reserve(kFrameHeaderBytes + n * per_point + 4);  // one allocation: a dense scan is megabytes
  format::begin(&w.str(), kFrameEnvelope);
  w.put(f.robot);
  w.put(f.time);
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 4; ++c) w.put(f.pose.matrix()(r, c));
  w.put(static_cast<uint32_t>(n));
  w.put(static_cast<uint32_t>(with_intensity ? 1u : 0u));
  std::string& out = w.str();
  const size_t at = out.size();
  out.resize(at + n * per_point);
  char* q = out.data() + at;
  const bool has_intensity = !f.points.intensity.empty();
  for (size_t i = 0; i < n; ++i, q += per_point) {
    const float v[4] = {f.points.x[i], f.points.y[i], f.points.z[i], has_intensity ? f.points.intensity[i] : 0.f};
    std::memcpy(q, v, per_point);
  }
  format::seal(&out);
  return std::move(out);
}

void FrameParser::reject(uint64_t* counter, std::string why, size_t skip) {
  ++*counter;
  resyncing_ = true;
  last_error_ = std::move(why);
  start_ += skip;
}

void FrameParser::feed(const char* bytes, size_t n, std::vector<Frame>* out) {
  buffer_.append(bytes, n);
  while (parse_one(out)) {
  }
  // Keep the buffer from growing: drop what has been consumed.
  if (start_ > 0 && (start_ > (1u << 16) || start_ == buffer_.size())) {
    buffer_.erase(0, start_);
    start_ = 0;
  }
}

bool FrameParser::parse_one(std::vector<Frame>* out) {
  const size_t avail = buffer_.size() - start_;
  if (avail < 4) return false;
  const char* p = buffer_.data() + start_;
  if (!format::has_magic(p, kFrameEnvelope)) {
    // Resynchronise on the next magic (or keep the last 3 bytes: it may start there).
    size_t k = 1;
    while (k + 4 <= avail && !format::has_magic(p + k, kFrameEnvelope)) ++k;
    if (k + 4 > avail) k = avail - 3;
    stats_.skipped_bytes += k;
    if (resyncing_) start_ += k;  // the rest of a frame refused already
    else reject(&stats_.bad_magic, "bad magic: skipped " + std::to_string(k) + " bytes to the next frame", k);
    resyncing_ = true;
    return true;
  }
  resyncing_ = false;
  if (avail < kFrameHeaderBytes) return false;
  const uint32_t version = format::version_at(p, kFrameEnvelope);
  uint32_t count = 0, flags = 0;
  std::memcpy(&count, p + 112, 4);
  std::memcpy(&flags, p + 116, 4);
  if (!format::readable_version(version, kFrameEnvelope)) {
    reject(&stats_.bad_version, format::version_refusal(version, kFrameEnvelope), 4);
    return true;
  }
  if (count > max_points_) {  // refused from the header: nothing is allocated for it
    reject(&stats_.too_large, "frame of " + std::to_string(count) + " points (the limit is " + std::to_string(max_points_) + ")", 4);
    return true;
  }
  const size_t per_point = (flags & 1u) ? 16 : 12;
  const size_t total = kFrameHeaderBytes + size_t(count) * per_point + 4;
  if (avail < total) return false;
  if (!format::checksum_ok(p, total)) {
    reject(&stats_.bad_checksum, "frame checksum mismatch", 4);
    return true;
  }
  Frame f;
  std::memcpy(&f.robot, p + 6, 2);
  std::memcpy(&f.time, p + 8, 8);
  Eigen::Matrix<double, 3, 4> m;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 4; ++c) std::memcpy(&m(r, c), p + 16 + 8 * (4 * r + c), 8);
  const Eigen::Matrix3d R = m.leftCols<3>();
  if (!m.allFinite() || !std::isfinite(f.time) || (R * R.transpose() - Eigen::Matrix3d::Identity()).norm() > 1e-3) {
    reject(&stats_.bad_values, "frame pose is not a rigid transform (or not finite)", total);
    return true;
  }
  f.pose.matrix().topRows<3>() = m;
  f.points.x.resize(count);
  f.points.y.resize(count);
  f.points.z.resize(count);
  f.points.intensity.resize(count);
  const char* q = p + kFrameHeaderBytes;
  for (uint32_t i = 0; i < count; ++i, q += per_point) {
    float v[4] = {0, 0, 0, 0};
    std::memcpy(v, q, per_point);
    f.points.x[i] = v[0];
    f.points.y[i] = v[1];
    f.points.z[i] = v[2];
    f.points.intensity[i] = v[3];
  }
  start_ += total;
  resyncing_ = false;
  ++stats_.frames;
  out->push_back(std::move(f));
  return true;
}

}  // namespace segmap::daemon
