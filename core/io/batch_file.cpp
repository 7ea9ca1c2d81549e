#include "core/io/batch_file.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstring>

#include "core/common/binary.hpp"
#include "core/common/files.hpp"
#include "segmap/format/envelope.hpp"

namespace segmap {
namespace {

constexpr format::Envelope kBatchRecord{"SMBT", 2, 1, 1, "batch record"};
// Bounds no real batch comes near; they keep a damaged length from asking for gigabytes.
constexpr uint32_t kMaxRecordBytes = 64u << 20;
constexpr uint32_t kMaxValues = 4096;

void put_floats(ByteWriter* w, const std::vector<float>& v) {
  w->put(static_cast<uint32_t>(v.size()));
  w->put_bytes(v.data(), v.size() * 4);
}

bool get_floats(ByteReader* r, std::vector<float>* v, const char* what) {
  uint32_t n = 0;
  if (!r->get_count(&n, 4, what)) return false;
  if (n > kMaxValues) return r->fail(std::string(what) + " of " + std::to_string(n) + " values");
  v->resize(n);
  if (!r->get_bytes(v->data(), n * 4u, what)) return false;
  for (float x : *v)
    if (!std::isfinite(x)) return r->fail(std::string(what) + " is not finite");
  return true;
}

bool get_vec3(ByteReader* r, Eigen::Vector3f* v, const char* what) {
  if (!r->get_bytes(v->data(), 12, what)) return false;
  return v->allFinite() || r->fail(std::string(what) + " is not finite");
}

}  // namespace

std::string encode_batch_record(const BatchRecord& rec) {
  return encode_batch_record(rec.seq, rec.follows, rec.end_of_stream, rec.batch);
}

std::string encode_batch_record(uint64_t seq, uint64_t follows, bool end_of_stream, const SegmentBatch& b) {
  ByteWriter w;
  format::begin(&w.str(), kBatchRecord);
  w.put(seq);
  w.put(follows);
  w.put(static_cast<uint8_t>(end_of_stream));
  w.put(static_cast<int32_t>(b.robot));
  w.put(b.time);
  const Eigen::Matrix<double, 3, 4> odometry = b.odometry.matrix().topRows<3>();
  w.put_bytes(odometry.data(), sizeof(double) * 12);
  w.put(static_cast<uint32_t>(b.described.size()));
  for (const auto& o : b.described) {
    w.put(static_cast<int64_t>(o.id));
    w.put_bytes(o.centroid.data(), 12);
    put_floats(&w, o.descriptor);
    put_floats(&w, o.aligned_descriptor);
    w.put(static_cast<int32_t>(o.semantic));
    w.put(static_cast<uint64_t>(o.points));
    w.put(static_cast<uint32_t>(o.sample.size()));
    for (const auto& q : o.sample) w.put_bytes(q.data(), 12);
    const Alignment& a = o.alignment;
    w.put(a.angle);
    for (const Eigen::Vector3f* v : {&a.min_corner, &a.scale, &a.fit, &a.centre_shift}) w.put_bytes(v->data(), 12);
  }
  w.put(static_cast<uint32_t>(b.merges.size()));
  for (const auto& m : b.merges) {
    w.put(static_cast<int64_t>(m.before));
    w.put(static_cast<int64_t>(m.after));
  }
  w.put(static_cast<uint32_t>(b.retired.size()));
  for (SegmentId id : b.retired) w.put(static_cast<int64_t>(id));
  format::seal(&w.str());
  const uint32_t length = static_cast<uint32_t>(w.str().size());
  std::string record(4, '\0');
  std::memcpy(record.data(), &length, 4);
  return record + w.str();
}

Status decode_batch_record(const std::string& bytes, size_t offset, const std::string& name, BatchRecord* out,
                           size_t* next) {
  const std::string at = name + ": record at offset " + std::to_string(offset);
  if (bytes.size() < offset + 4) return Error{at + ": cut off in its length"};
  uint32_t length = 0;
  std::memcpy(&length, bytes.data() + offset, 4);
  if (length < kBatchRecord.min_bytes() || length > kMaxRecordBytes)
    return Error{at + ": a length of " + std::to_string(length) + " bytes"};
  if (bytes.size() - offset - 4 < length)
    return Error{at + ": cut off (" + std::to_string(length) + " bytes, " + std::to_string(bytes.size() - offset - 4) + " there)"};
  const std::string envelope = bytes.substr(offset + 4, length);
  uint32_t version = 0;
  std::string error;
  if (!format::open(envelope, kBatchRecord, at, &version, &error)) return Error{error};
  ByteReader r(envelope, envelope.size() - 4, at);
  BatchRecord rec;
  SegmentBatch& b = rec.batch;
  uint8_t eos = 0;
  int32_t robot = 0;
  Eigen::Matrix<double, 3, 4> odometry;
  uint32_t views = 0;
  if (!r.skip(kBatchRecord.header_bytes(), "header") || !r.get(&rec.seq, "seq") || !r.get(&rec.follows, "follows") ||
      !r.get(&eos, "end of stream") || !r.get(&robot, "robot") || !r.get(&b.time, "time") ||
      !r.get_bytes(odometry.data(), sizeof(double) * 12, "odometry") || !r.get_count(&views, 60, "view count"))
    return Error{r.error()};
  if (eos > 1 || !std::isfinite(b.time) || !odometry.allFinite() || rec.follows >= rec.seq)
    return Error{at + ": end of stream flag, time, odometry or follows (" + std::to_string(rec.follows) +
                 " of batch " + std::to_string(rec.seq) + ") out of range"};
  rec.end_of_stream = eos != 0;
  b.robot = robot;
  b.odometry.matrix().topRows<3>() = odometry;
  b.odometry.matrix().row(3) << 0, 0, 0, 1;
  b.described.resize(views);
  for (auto& o : b.described) {
    int64_t id = 0;
    int32_t semantic = 0;
    uint64_t points = 0;
    uint32_t samples = 0;
    if (!r.get(&id, "view id") || !get_vec3(&r, &o.centroid, "centroid") || !get_floats(&r, &o.descriptor, "descriptor") ||
        !get_floats(&r, &o.aligned_descriptor, "aligned descriptor") || !r.get(&semantic, "semantic") ||
        !r.get(&points, "points") || !r.get_count(&samples, 12, "sample size"))
      return Error{r.error()};
    o.id = id;
    o.semantic = semantic;
    o.points = points;
    o.sample.resize(samples);
    for (auto& q : o.sample)
      if (!get_vec3(&r, &q, "sample point")) return Error{r.error()};
    Alignment& a = o.alignment;
    if (!r.get(&a.angle, "alignment")) return Error{r.error()};
    for (Eigen::Vector3f* v : {&a.min_corner, &a.scale, &a.fit, &a.centre_shift})
      if (!get_vec3(&r, v, "alignment")) return Error{r.error()};
    if (!std::isfinite(a.angle)) return Error{at + ": alignment angle is not finite"};
  }
  uint32_t merges = 0, retired = 0;
  if (!r.get_count(&merges, 16, "merge count")) return Error{r.error()};
  b.merges.resize(merges);
  for (auto& m : b.merges) {
    int64_t before = 0, after = 0;
    if (!r.get(&before, "merge") || !r.get(&after, "merge")) return Error{r.error()};
    m.before = before;
    m.after = after;
  }
  if (!r.get_count(&retired, 8, "retired count")) return Error{r.error()};
  b.retired.resize(retired);
  for (auto& id : b.retired) {
    int64_t v = 0;
    if (!r.get(&v, "retired")) return Error{r.error()};
    id = v;
  }
  if (r.offset() != envelope.size() - 4)
    return Error{at + ": " + std::to_string(envelope.size() - 4 - r.offset()) + " unexpected bytes"};
  *out = std::move(rec);
  *next = offset + 4 + length;
  return Status::Ok();
}

Status read_batch_file(const std::string& path, std::vector<BatchRecord>* out) {
  auto bytes = read_file(path);
  if (!bytes) return Error{bytes.error()};
  for (size_t offset = 0; offset < bytes->size();) {
    BatchRecord r;
    size_t next = 0;
    if (auto s = decode_batch_record(*bytes, offset, path, &r, &next); !s)
      return Error{s.error() + " (" + std::to_string(out->size()) + " whole records before it)"};
    out->push_back(std::move(r));
    offset = next;
  }
  return Status::Ok();
}

BatchFileWriter::~BatchFileWriter() {
  if (fd_ >= 0) ::close(fd_);
}

Status BatchFileWriter::open(const std::string& path) {
  if (fd_ >= 0) ::close(fd_);
  path_ = path;
  std::string why;
  if (!ensure_parent_directory(path, &why, nullptr)) return Error{why};
  next_seq_ = 1;
  fd_ = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_APPEND | O_CLOEXEC, 0644);
  if (fd_ < 0) return Error{path + ": cannot create the batch recording: " + std::strerror(errno)};
  return Status::Ok();
}

Status BatchFileWriter::append(const BatchRecord& r) { return write(r.seq, encode_batch_record(r)); }

Status BatchFileWriter::record(const SegmentBatch& batch) {
  const uint64_t seq = next_seq_;
  return write(seq, encode_batch_record(seq, seq - 1, false, batch));
}

Status BatchFileWriter::end() {
  const uint64_t seq = next_seq_;
  if (auto s = write(seq, encode_batch_record(seq, seq - 1, true, SegmentBatch{})); !s) return s;
  return close();
}

Status BatchFileWriter::write(uint64_t seq, const std::string& bytes) {
  if (fd_ < 0) return Error{path_ + ": the batch recording is not open"};
  const ssize_t n = ::write(fd_, bytes.data(), bytes.size());
  if (n != static_cast<ssize_t>(bytes.size()))
    return Error{path_ + ": cannot record batch " + std::to_string(seq) + ": " +
                 (n < 0 ? std::strerror(errno) : "a short write (the disk is full?)")};
  next_seq_ = seq + 1;
  return Status::Ok();
}

Status BatchFileWriter::close() {
  if (fd_ < 0) return Status::Ok();
  const bool synced = ::fsync(fd_) == 0;
  const int err = errno;
  ::close(fd_);
  fd_ = -1;
  if (!synced) return Error{path_ + ": cannot sync the batch recording: " + std::strerror(err)};
  return Status::Ok();
}

}  // namespace segmap
