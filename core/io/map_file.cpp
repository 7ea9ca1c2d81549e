#include "core/io/map_file.hpp"

#include "core/common/binary.hpp"
#include "core/description/turns.hpp"
#include "segmap/format/envelope.hpp"

namespace segmap {
namespace {

// Version 2 adds each segment's alignment and local_T_odometry (reconstruction);
// version 3 its descriptor as aligned when the map's is the mean over turns;
// version 4 what made the descriptors (DescriptorIdentity) after the version;
// version 5 the fleet's stream positions at the end.
constexpr format::Envelope kMapFile{"SEGMAPMP", 4, 1, 5, "map"};
constexpr size_t kMaxRobotName = 64;  // the wire's robot name bound (dds/segmap_wire.idl)
constexpr const char* kMethods[] = {"", "eigen", "cnn"};  // DescriptorIdentity::method by its code in the file

void put_identity(ByteWriter* w, const DescriptorIdentity& d) {
  uint8_t code = 0;
  for (uint8_t c = 1; c < 3; ++c)
    if (d.method == kMethods[c]) code = c;
  w->put(code);
  w->put(d.model_crc);
  w->put(static_cast<uint32_t>(d.size));
  w->put(static_cast<uint32_t>(d.turns));
}

bool get_identity(ByteReader* r, DescriptorIdentity* d) {
  uint8_t code = 0;
  uint32_t size = 0, turns = 0;
  if (!r->get(&code, "descriptor method") || !r->get(&d->model_crc, "model crc") || !r->get(&size, "descriptor size") ||
      !r->get(&turns, "turns"))
    return false;
  if (code > 2) return r->fail("descriptor method code " + std::to_string(code));
  if (size > 4096 || turns < 1 || turns > static_cast<uint32_t>(kMaxTurns))
    return r->fail("descriptor size " + std::to_string(size) + " or turns " + std::to_string(turns) + " out of range");
  d->method = kMethods[code];
  d->size = static_cast<int>(size);
  d->turns = static_cast<int>(turns);
  return true;
}

void put_alignment(ByteWriter* w, const Alignment& a, const Eigen::Isometry3f& T) {
  w->put(a.angle);
  for (const Eigen::Vector3f* v : {&a.min_corner, &a.scale, &a.fit, &a.centre_shift}) w->put_bytes(v->data(), 12);
  const Eigen::Matrix<float, 3, 4> m = T.matrix().topRows<3>();
  w->put_bytes(m.data(), 48);
}

bool get_alignment(ByteReader* r, Alignment* a, Eigen::Isometry3f* T) {
  Eigen::Matrix<float, 3, 4> m;
  bool ok = r->get(&a->angle, "alignment");
  for (Eigen::Vector3f* v : {&a->min_corner, &a->scale, &a->fit, &a->centre_shift}) ok = ok && r->get_bytes(v->data(), 12, "alignment");
  ok = ok && r->get_bytes(m.data(), 48, "local_T_odometry");
  if (!ok) return false;
  T->matrix().topRows<3>() = m;
  T->matrix().row(3) << 0, 0, 0, 1;
  if (!m.allFinite() || !a->fit.allFinite()) return r->fail("alignment is not finite");
  return true;
}

// The envelope checked; a reader over the body, and the file's version.
Result<uint32_t> open_map(const std::string& b, const std::string& name) {
  uint32_t version = 0;
  std::string error;
  if (!format::open(b, kMapFile, name, &version, &error)) return Error{error};
  return version;
}

}  // namespace

std::string encode_map_file(const DescriptorIdentity& made_by, const PoseGraph& graph, const TargetMap& map,
                            const std::map<SegmentId, SegmentPlacement>& placed,
                            const std::vector<StreamPosition>& streams) {
  ByteWriter w;
  format::begin(&w.str(), kMapFile);
  put_identity(&w, made_by);
  graph.serialize(&w);
  w.put(static_cast<uint32_t>(map.size()));
  for (const auto& [id, s] : map.segments()) {
    const SegmentPlacement& p = placed.at(id);
    w.put(static_cast<int64_t>(id));
    w.put(static_cast<int32_t>(s.robot));
    w.put(s.time);
    w.put_bytes(s.centroid.data(), 12);
    w.put(static_cast<uint32_t>(s.descriptor.size()));
    w.put_bytes(s.descriptor.data(), s.descriptor.size() * 4);
    w.put(static_cast<int32_t>(s.semantic));
    w.put(static_cast<uint64_t>(s.points));
    w.put(static_cast<int32_t>(p.link.robot));
    w.put(static_cast<uint64_t>(p.link.index));
    w.put_bytes(p.local.data(), 12);
    w.put(static_cast<uint32_t>(p.local_sample.size()));
    for (const auto& q : p.local_sample) w.put_bytes(q.data(), 12);
    w.put(static_cast<uint8_t>(p.has_alignment));
    put_alignment(&w, p.alignment, p.local_T_odometry);
    w.put(static_cast<uint32_t>(p.aligned_descriptor.size()));
    w.put_bytes(p.aligned_descriptor.data(), p.aligned_descriptor.size() * 4);
  }
  w.put(static_cast<uint32_t>(streams.size()));
  for (const auto& st : streams) {
    const std::string name = st.robot.substr(0, kMaxRobotName);
    w.put(static_cast<uint16_t>(name.size()));
    w.put_bytes(name.data(), name.size());
    w.put(static_cast<int32_t>(st.id));
    w.put(st.seq);
  }
  format::seal(&w.str());
  return w.str();
}

Result<DescriptorIdentity> read_map_descriptor(const std::string& b, const std::string& name) {
  auto version = open_map(b, name);
  if (!version) return Error{version.error()};
  DescriptorIdentity d;
  ByteReader r(b, b.size() - 4, name);
  if (!r.skip(kMapFile.header_bytes(), "header")) return Error{r.error()};
  if (*version >= 4 && !get_identity(&r, &d)) return Error{r.error()};
  return d;
}

Status decode_map_file(const std::string& b, const std::string& path, MapState* out) {
  auto version_read = open_map(b, path);
  if (!version_read) return Error{version_read.error()};
  const uint32_t version = *version_read;
  ByteReader r(b, b.size() - 4, path);
  if (!r.skip(kMapFile.header_bytes(), "header")) return Error{r.error()};
  DescriptorIdentity& made_by = out->made_by;
  if (version >= 4 && !get_identity(&r, &made_by)) return Error{r.error()};
  if (!out->graph.deserialize(&r)) return Error{r.error()};
  uint32_t n = 0;
  if (!r.get_count(&n, 64, "segment count")) return Error{r.error()};
  for (uint32_t k = 0; k < n; ++k) {
    MapSegment s;
    SegmentPlacement p;
    int64_t id = 0;
    int32_t robot = 0, semantic = 0, link_robot = 0;
    uint32_t dim = 0, samples = 0;
    uint64_t points = 0, link_index = 0;
    if (!r.get(&id, "segment id") || !r.get(&robot, "segment robot") || !r.get(&s.time, "segment time") ||
        !r.get_bytes(s.centroid.data(), 12, "segment centroid") || !r.get_count(&dim, 4, "descriptor size"))
      return Error{r.error()};
    if (made_by.known() && dim != static_cast<uint32_t>(made_by.size))
      return Error{path + ": segment " + std::to_string(id) + " has a descriptor of " + std::to_string(dim) +
                   " values in a map of " + made_by.describe()};
    s.descriptor.resize(dim);
    if (!r.get_bytes(s.descriptor.data(), dim * 4u, "descriptor") || !r.get(&semantic, "semantic") ||
        !r.get(&points, "points") || !r.get(&link_robot, "link robot") || !r.get(&link_index, "link keyframe") ||
        !r.get_bytes(p.local.data(), 12, "local centroid") || !r.get_count(&samples, 12, "sample size"))
      return Error{r.error()};
    p.local_sample.resize(samples);
    for (auto& q : p.local_sample)
      if (!r.get_bytes(q.data(), 12, "sample point")) return Error{r.error()};
    if (version >= 2) {
      uint8_t has = 0;
      if (!r.get(&has, "alignment flag") || !get_alignment(&r, &p.alignment, &p.local_T_odometry)) return Error{r.error()};
      p.has_alignment = has != 0;
    }
    if (version >= 3) {
      uint32_t aligned = 0;
      if (!r.get_count(&aligned, 4, "aligned descriptor size")) return Error{r.error()};
      if (aligned != 0 && aligned != dim)
        return Error{path + ": segment " + std::to_string(id) + " has an aligned descriptor of " +
                     std::to_string(aligned) + " values beside one of " + std::to_string(dim)};
      p.aligned_descriptor.resize(aligned);
      if (!r.get_bytes(p.aligned_descriptor.data(), aligned * 4u, "aligned descriptor")) return Error{r.error()};
    }
    if (link_index >= out->graph.keyframes(link_robot)) return Error{path + ": segment " + std::to_string(id) + " links to an unknown keyframe"};
    s.id = id;
    s.robot = robot;
    s.semantic = semantic;
    s.points = points;
    p.link = {link_robot, static_cast<size_t>(link_index)};
    p.time = s.time;
    out->map.upsert(s);
    out->placed[id] = std::move(p);
  }
  if (version >= 5) {
    uint32_t streams = 0;
    if (!r.get_count(&streams, 14, "stream count")) return Error{r.error()};
    for (uint32_t k = 0; k < streams; ++k) {
      uint16_t len = 0;
      StreamPosition st;
      int32_t id = 0;
      if (!r.get(&len, "stream robot name")) return Error{r.error()};
      if (len == 0 || len > kMaxRobotName) return Error{path + ": stream " + std::to_string(k) + " has a robot name of " +
                                                        std::to_string(len) + " bytes (1 to 64) at offset " + std::to_string(r.offset())};
      st.robot.resize(len);
      if (!r.get_bytes(st.robot.data(), len, "stream robot name") || !r.get(&id, "stream robot id") ||
          !r.get(&st.seq, "stream seq"))
        return Error{r.error()};
      st.id = id;
      if (id < 0) return Error{path + ": stream of robot '" + st.robot + "' names robot id " + std::to_string(id)};
      for (const auto& other : out->streams)
        if (other.robot == st.robot || other.id == st.id)
          return Error{path + ": stream of robot '" + st.robot + "' twice (name or id " + std::to_string(id) + ")"};
      out->streams.push_back(std::move(st));
    }
  }
  if (r.offset() != b.size() - 4) return Error{path + ": " + std::to_string(b.size() - 4 - r.offset()) + " unexpected bytes at offset " + std::to_string(r.offset())};
  return Status::Ok();
}

}  // namespace segmap
