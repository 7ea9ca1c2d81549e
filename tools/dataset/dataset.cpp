#include "tools/dataset/dataset.hpp"

#include <algorithm>
#include <charconv>
#include <filesystem>
#include <limits>
#include <map>
#include <memory>
#include <numeric>
#include <random>
#include <sstream>

#include "core/common/binary.hpp"
#include "core/common/files.hpp"
#include "core/common/flat_hash_map.hpp"
#include "core/io/kitti.hpp"
#include "tools/dataset/label_votes.hpp"
#include "tools/dataset/last_views.hpp"
#include "tools/dataset/point_index.hpp"
#include "tools/dataset/sequences.hpp"
#include "segmap/format/envelope.hpp"
#include "segmap/kernels/model.hpp"

namespace segmap::dataset {
namespace {

// "SEGMAPDS" | u32 version | sources | observations | CRC-32 (segmap/format/envelope.hpp).
// Version 2: a view's semantic may be kUnknownSemantic (unlabelled data).
constexpr format::Envelope kDatasetFile{"SEGMAPDS", 4, 1, 2, "dataset"};

}  // namespace

uint8_t semantic_of_kitti_class(uint16_t c) {
  // SemanticKITTI: 10 car, 13 bus, 15 motorcycle, 16 on-rails, 18 truck, 20 other-vehicle,
  // 252-259 the moving variants; 50 building.
  if (c == 10 || c == 13 || c == 15 || c == 16 || c == 18 || c == 20 || (c >= 252 && c <= 259)) return kVehicle;
  if (c == 50) return kBuilding;
  return kOtherClass;
}

bool BuildParams::IsValid(std::string* error) const {
  if (!(min_purity > 0.5 && min_purity <= 1.0)) { *error = "min_purity must be in (0.5, 1]"; return false; }
  if (!front_end.description.keep_view_points) { *error = "the dataset needs the views' points (keep_view_points)"; return false; }
  return true;
}

Status build_from_sequence(const std::string& dir, uint16_t run, uint32_t object_offset, const BuildParams& params,
                           Dataset* out, const std::function<void(size_t, size_t)>& progress) {
  std::string why;
  if (!params.IsValid(&why)) return Error{"dataset: " + why};
  auto seq = io::open_kitti_sequence(dir);
  if (!seq) return Error{seq.error()};
  if (seq->label_files.size() != seq->scan_files.size())
    return Error{dir + ": the dataset needs labels/NNNNNN.label for every scan (ground-truth objects)"};
  if (seq->poses.size() != seq->scan_files.size())
    return Error{dir + ": the dataset needs poses.txt (ground truth) for every scan"};

  FrontEnd fe(params.front_end, run);
  LabelVotes votes;
  const double prune_radius = params.front_end.local_map.radius_m + 10.0;
  const double voxel = params.front_end.local_map.voxel_size_m;
  const size_t n = seq->scan_files.size();
  RunSequences sequences(*out, run, params.min_points);

  for (size_t i = 0; i < n; ++i) {
    auto scan = io::read_kitti_bin(seq->scan_files[i]);
    if (!scan) return Error{scan.error()};
    auto labels = io::read_semantic_kitti_labels(seq->label_files[i], scan->size());
    if (!labels) return Error{labels.error()};
    scan->label = std::move(*labels);
    const StampedPose pose{seq->times.empty() ? 0.1 * static_cast<double>(i) : seq->times[i], seq->poses[i]};
    const FrameResult& r = fe.process(*scan, pose);
    const PointCloud& pts = fe.filtered();
    for (size_t k = 0; k < pts.size(); ++k)
      votes.add(DynamicVoxelGrid::key_of(fe.local_map().cell_of(pts.point(k))), pts.label[k]);

    for (const DescribedView& d : r.described) {
      std::optional<Observation> o = sequences.view(fe, d);
      if (!o) continue;
      std::map<uint32_t, size_t> count;
      for (const auto& p : o->points) ++count[votes.label(DynamicVoxelGrid::key_of(fe.local_map().cell_of(p)))];
      auto best = std::max_element(count.begin(), count.end(),
                                   [](const auto& a, const auto& b) { return a.second < b.second; });
      const uint32_t label = best->first;
      const bool pure = static_cast<double>(best->second) >= params.min_purity * static_cast<double>(o->points.size());
      const uint32_t instance = io::instance_id(label);
      o->object = pure && instance != 0 ? instance + object_offset : 0;
      o->semantic = semantic_of_kitti_class(io::semantic_class(label));
      out->observations.push_back(std::move(*o));
    }
    if (i % 100 == 99) {
      const Eigen::Vector3d robot = seq->poses[i].translation();
      votes.prune([&](uint64_t key) {
        const Eigen::Vector3d c = DynamicVoxelGrid::cell_of_key(key).cast<double>() * voxel;
        return (c - robot).head<2>().norm() < prune_radius;
      });
    }
    if (progress) progress(i + 1, n);
  }
  out->sources.resize(std::max<size_t>(out->sources.size(), run + 1u));
  out->sources[run] = dir;
  // Views of one sequence were appended frame by frame, interleaved with
  // others: make sequences contiguous (stable, so views stay in order).
  std::stable_sort(out->observations.begin(), out->observations.end(),
                   [](const Observation& a, const Observation& b) { return a.sequence < b.sequence; });
  return Status::Ok();
}

Status build_from_folders(const std::vector<std::string>& dirs, const BuildParams& params, Dataset* out,
                          const std::function<void(size_t, size_t, size_t)>& progress) {
  // Worlds already in `out` keep their ids: new ones start above them.
  uint32_t next = 0;
  for (const auto& o : out->observations)
    if (o.object != 0) next = std::max(next, (o.object >> 16) + 1);
  std::map<std::string, uint32_t> world_offset;
  for (size_t r = 0; r < dirs.size(); ++r) {
    auto world = read_file(dirs[r] + "/world.json");
    const std::string key = world ? *world : dirs[r];
    auto [it, fresh] = world_offset.try_emplace(key, next << 16);
    if (fresh) ++next;
    const uint16_t run = static_cast<uint16_t>(out->sources.size());
    Status s = build_from_sequence(dirs[r], run, it->second, params, out, [&](size_t i, size_t n) {
      if (progress) progress(r, i, n);
    });
    if (!s) return s;
  }
  return Status::Ok();
}

Result<Dataset> load_or_build(const std::string& path, const BuildParams& params) {
  std::error_code ec;
  if (!std::filesystem::is_directory(path, ec)) return load_dataset(path);
  Dataset d;
  if (Status s = build_from_folders({path}, params, &d); !s) return Error{s.error()};
  return d;
}

Status save_dataset(const Dataset& d, const std::string& path) {
  ByteWriter w;
  format::begin(&w.str(), kDatasetFile);
  w.put(static_cast<uint32_t>(d.sources.size()));
  for (const auto& s : d.sources) {
    w.put(static_cast<uint32_t>(s.size()));
    w.put_bytes(s.data(), s.size());
  }
  w.put(static_cast<uint64_t>(d.observations.size()));
  for (const auto& o : d.observations) {
    w.put(o.sequence); w.put(o.view); w.put(o.object); w.put(o.semantic); w.put(o.run); w.put(o.time);
    w.put(o.centroid.x()); w.put(o.centroid.y()); w.put(o.centroid.z());
    w.put(static_cast<uint32_t>(o.points.size()));
    w.put_bytes(o.points.data(), o.points.size() * sizeof(Eigen::Vector3f));
  }
  format::seal(&w.str());
  return write_file_atomically(path, w.str());
}

Result<Dataset> load_dataset(const std::string& path) {
  auto bytes = read_file(path);
  if (!bytes) return Error{bytes.error()};
  const std::string& b = *bytes;
  uint32_t version = 0, nsources = 0;
  std::string error;
  if (!format::open(b, kDatasetFile, path, &version, &error)) return Error{error};
  ByteReader r(b, b.size() - 4, path);
  r.skip(kDatasetFile.header_bytes(), "header");
  Dataset d;
  if (!r.get_count(&nsources, 4, "source count")) return Error{r.error()};
  for (uint32_t i = 0; i < nsources; ++i) {
    uint32_t len = 0;
    if (!r.get_count(&len, 1, "source name")) return Error{r.error()};
    std::string s(len, '\0');
    r.get_bytes(s.data(), len, "source name");
    d.sources.push_back(std::move(s));
  }
  uint64_t nobs = 0;
  if (!r.get(&nobs, "observation count")) return Error{r.error()};
  constexpr size_t kObsHeader = 4 * 3 + 1 + 2 + 8 + 12 + 4;
  if (nobs > (b.size() - r.offset()) / kObsHeader) { r.fail("observation count"); return Error{r.error()}; }
  d.observations.resize(nobs);
  for (auto& o : d.observations) {
    float c[3];
    uint32_t np = 0;
    bool ok = r.get(&o.sequence, "sequence") && r.get(&o.view, "view") && r.get(&o.object, "object") &&
              r.get(&o.semantic, "semantic") && r.get(&o.run, "run") && r.get(&o.time, "time") &&
              r.get(&c[0], "centroid") && r.get(&c[1], "centroid") && r.get(&c[2], "centroid") &&
              r.get_count(&np, sizeof(Eigen::Vector3f), "point count");
    if (!ok) return Error{r.error()};
    o.centroid = {c[0], c[1], c[2]};
    o.points.resize(np);
    r.get_bytes(o.points.data(), np * sizeof(Eigen::Vector3f), "points");
    if (o.semantic > kBuilding && !(o.semantic == kUnknownSemantic && version >= 2)) {
      r.fail("semantic class " + std::to_string(o.semantic));
      return Error{r.error()};
    }
  }
  if (r.offset() != b.size() - 4) { r.fail("trailing bytes"); return Error{r.error()}; }
  return d;
}

// ---- segmappy import ----
namespace {

// Space-separated numeric rows. The reference's reader takes the first line
// as a header (reference §13.2): a first line that is not numeric is skipped.
Result<std::vector<std::vector<double>>> read_rows(const std::string& path, size_t min_columns) {
  auto text = read_file(path);
  if (!text) return Error{text.error()};
  std::vector<std::vector<double>> rows;
  std::istringstream in(*text);
  std::string line;
  int number = 0;
  while (std::getline(in, line)) {
    ++number;
    std::vector<double> row;
    const char* p = line.data();
    const char* end = p + line.size();
    bool bad = false;
    while (p < end) {
      while (p < end && (*p == ' ' || *p == '\t' || *p == ',' || *p == '\r')) ++p;
      if (p >= end) break;
      double v = 0;
      auto [q, ec] = std::from_chars(p, end, v);
      if (ec != std::errc()) { bad = true; break; }
      row.push_back(v);
      p = q;
    }
    if (row.empty() && !bad) continue;
    if (bad || row.size() < min_columns) {
      if (number == 1 && rows.empty()) continue;  // header line
      return Error{path + ":" + std::to_string(number) + ": expected " + std::to_string(min_columns) +
                   " or more numbers"};
    }
    rows.push_back(std::move(row));
  }
  return rows;
}

bool exists(const std::string& path) { return read_file(path).ok(); }

struct UnionFind {
  std::map<int64_t, int64_t> parent;
  int64_t find(int64_t a) {
    auto it = parent.try_emplace(a, a).first;
    if (it->second == a) return a;
    return it->second = find(it->second);
  }
  void join(int64_t a, int64_t b) { parent[find(a)] = find(b); }
};

}  // namespace

Result<Dataset> import_segmappy(const std::string& folder) {
  const std::string segments_path = folder + "/segments_database.csv";
  auto rows = read_rows(segments_path, 5);
  if (!rows) return Error{rows.error()};
  Dataset d;
  d.sources.push_back(folder);
  std::map<std::pair<int64_t, int64_t>, size_t> index;  // (segment id, view) -> observation
  std::vector<int64_t> segment_of;
  for (size_t i = 0; i < rows->size(); ++i) {
    const auto& r = (*rows)[i];
    const auto key = std::make_pair(static_cast<int64_t>(r[0]), static_cast<int64_t>(r[1]));
    auto [it, fresh] = index.try_emplace(key, d.observations.size());
    if (fresh) {
      if (!d.observations.empty() && segment_of.back() == key.first && d.observations.back().view > key.second)
        return Error{segments_path + ": views of segment " + std::to_string(key.first) + " out of order"};
      d.observations.emplace_back();
      d.observations.back().view = static_cast<uint32_t>(key.second);
      segment_of.push_back(key.first);
    } else if (it->second + 1 != d.observations.size()) {
      return Error{segments_path + ": segment " + std::to_string(key.first) + " view " + std::to_string(key.second) +
                   " appears twice (not contiguous)"};
    }
    d.observations[it->second].points.emplace_back(r[2], r[3], r[4]);
  }
  if (d.observations.empty()) return Error{segments_path + ": no points"};

  // Objects: segments joined by merge events and match groups.
  UnionFind objects;
  for (int64_t s : segment_of) objects.find(s);
  const std::string merges_path = folder + "/merge_events_database.csv";
  if (exists(merges_path)) {
    auto m = read_rows(merges_path, 3);
    if (!m) return Error{m.error()};
    for (const auto& r : *m) objects.join(static_cast<int64_t>(r[1]), static_cast<int64_t>(r[2]));
  }
  const std::string matches_path = folder + "/matches_database.csv";
  if (exists(matches_path)) {
    auto m = read_rows(matches_path, 1);
    if (!m) return Error{m.error()};
    for (const auto& r : *m)
      for (size_t k = 1; k < r.size(); ++k) objects.join(static_cast<int64_t>(r[0]), static_cast<int64_t>(r[k]));
  }
  std::map<int64_t, uint32_t> object_id, sequence_id;
  std::map<int64_t, uint8_t> semantic;
  const std::string labels_path = folder + "/labels_database.csv";
  if (exists(labels_path)) {
    auto l = read_rows(labels_path, 2);
    if (!l) return Error{l.error()};
    for (size_t i = 0; i < l->size(); ++i) {
      const double v = (*l)[i][1];
      if (v != 0 && v != 1 && v != 2)
        return Error{labels_path + ": label " + std::to_string(v) + " (expected 0 other, 1 car, 2 building)"};
      semantic[static_cast<int64_t>((*l)[i][0])] = static_cast<uint8_t>(v);
    }
  }
  std::map<std::pair<int64_t, int64_t>, double> times;
  const std::string times_path = folder + "/timestamps_database.csv";
  if (exists(times_path)) {
    auto t = read_rows(times_path, 3);
    if (!t) return Error{t.error()};
    for (const auto& r : *t) times[{static_cast<int64_t>(r[0]), static_cast<int64_t>(r[1])}] = r[2] * 1e-9;
  }
  for (size_t i = 0; i < d.observations.size(); ++i) {
    Observation& o = d.observations[i];
    const int64_t s = segment_of[i];
    o.sequence = sequence_id.try_emplace(s, static_cast<uint32_t>(sequence_id.size())).first->second;
    o.object = object_id.try_emplace(objects.find(s), static_cast<uint32_t>(object_id.size() + 1)).first->second;
    if (auto it = semantic.find(s); it != semantic.end()) o.semantic = it->second;
    if (auto it = times.find({s, o.view}); it != times.end()) o.time = it->second;
    Eigen::Vector3d c = Eigen::Vector3d::Zero();
    for (const auto& p : o.points) c += p.cast<double>();
    o.centroid = (c / static_cast<double>(o.points.size())).cast<float>();
  }
  return d;
}

void append(Dataset* a, Dataset b) {
  uint32_t seq0 = 0;
  for (const auto& o : a->observations) seq0 = std::max(seq0, o.sequence + 1);
  const uint16_t run0 = static_cast<uint16_t>(a->sources.size());
  for (auto& o : b.observations) {
    o.sequence += seq0;
    o.run = static_cast<uint16_t>(o.run + run0);
    a->observations.push_back(std::move(o));
  }
  for (auto& s : b.sources) a->sources.push_back(std::move(s));
}

bool CorrespondenceParams::IsValid(std::string* error) const {
  if (!(min_gap_s >= 0)) { *error = "min_gap_s must be >= 0"; return false; }
  if (!(max_centroid_distance_m > 0)) { *error = "max_centroid_distance_m must be > 0"; return false; }
  if (!(min_overlap >= 0 && min_overlap <= 1)) { *error = "min_overlap must be in [0, 1]"; return false; }
  if (min_overlap > 0 && !(overlap_radius_m > 0 && overlap_radius_m < 100)) {
    *error = "overlap_radius_m must be in (0, 100) m";
    return false;
  }
  return true;
}

CorrespondenceParams same_object_correspondence() {
  CorrespondenceParams p;
  p.max_centroid_distance_m = std::numeric_limits<double>::infinity();
  p.min_overlap = 0;
  return p;
}

bool parse_class_by(const std::string& name, ClassBy* by) {
  if (name == "object") *by = ClassBy::object;
  else if (name == "segment") *by = ClassBy::segment;
  else return false;
  return true;
}

const char* class_by_name(ClassBy by) { return by == ClassBy::object ? "object" : "segment"; }

namespace {

// Pairs of sequences (a < b) of one object whose last views correspond
// geometrically; across passes only, or also within one.
SequencePairs linked_sequences(const Dataset& d, const CorrespondenceParams& params, bool other_pass_only) {
  LastViews views(d, params);
  std::map<uint32_t, std::vector<size_t>> by_object;
  for (size_t s = 0; s < views.sequences().size(); ++s)
    if (views.last(s).object != 0) by_object[views.last(s).object].push_back(s);
  SequencePairs out;
  for (const auto& [obj, list] : by_object)
    for (size_t i = 0; i < list.size(); ++i)
      for (size_t j = i + 1; j < list.size(); ++j)
        if ((!other_pass_only || views.other_passes(list[i], list[j])) && views.correspond(list[i], list[j]))
          out.emplace_back(list[i], list[j]);
  return out;
}

}  // namespace

std::vector<int> classes_of(const Classes& c, const std::vector<size_t>& observations) {
  std::vector<int> out;
  out.reserve(observations.size());
  for (size_t i : observations) out.push_back(c.of_observation[i]);
  return out;
}

Classes assign_classes(const Dataset& d, size_t min_class_size, ClassBy by) {
  // A group key per observation (UINT64_MAX: none): the object, or the root
  // sequence of the segment's linked group.
  std::vector<uint64_t> group(d.observations.size(), UINT64_MAX);
  if (by == ClassBy::object) {
    for (size_t i = 0; i < d.observations.size(); ++i)
      if (d.observations[i].object != 0) group[i] = d.observations[i].object;
  } else {
    const auto seqs = sequence_ranges(d);
    std::vector<size_t> parent(seqs.size());
    std::iota(parent.begin(), parent.end(), size_t{0});
    for (auto [a, b] : linked_sequences(d, CorrespondenceParams{}, false)) parent[root(parent, a)] = root(parent, b);
    for (size_t s = 0; s < seqs.size(); ++s)
      for (size_t i = seqs[s].first; i < seqs[s].second; ++i) group[i] = root(parent, s);
  }
  std::map<uint64_t, size_t> size;
  for (uint64_t g : group)
    if (g != UINT64_MAX) ++size[g];
  Classes c;
  std::map<uint64_t, int> number;
  c.of_observation.assign(d.observations.size(), -1);
  for (size_t i = 0; i < d.observations.size(); ++i) {
    if (group[i] == UINT64_MAX || size[group[i]] < min_class_size) continue;
    auto [it, fresh] = number.try_emplace(group[i], c.count);
    if (fresh) ++c.count;
    c.of_observation[i] = it->second;
  }
  return c;
}

std::vector<std::pair<size_t, size_t>> sequence_ranges(const Dataset& d) {
  std::vector<std::pair<size_t, size_t>> r;
  for (size_t i = 0; i < d.observations.size(); ++i) {
    if (i == 0 || d.observations[i].sequence != d.observations[i - 1].sequence) r.emplace_back(i, i);
    r.back().second = i + 1;
  }
  return r;
}

Split split_by_sequence(const Dataset& d, const Classes& c, double fraction, uint64_t seed) {
  const auto seqs = sequence_ranges(d);
  // Per class: the sequence whose last view is largest.
  std::map<int, std::pair<size_t, size_t>> largest;  // class -> (points, sequence)
  for (size_t s = 0; s < seqs.size(); ++s) {
    const size_t last = seqs[s].second - 1;
    const int cls = c.of_observation[last];
    if (cls < 0) continue;
    const size_t pts = d.observations[last].points.size();
    auto [it, fresh] = largest.try_emplace(cls, pts, s);
    if (!fresh && pts > it->second.first) it->second = {pts, s};
  }
  std::mt19937_64 rng(seed);
  std::bernoulli_distribution to_validation(fraction);
  Split split;
  for (size_t s = 0; s < seqs.size(); ++s) {
    const int cls = c.of_observation[seqs[s].first];
    if (cls < 0) continue;
    const bool validation = largest[cls].second != s && to_validation(rng);
    for (size_t i = seqs[s].first; i < seqs[s].second; ++i)
      if (c.of_observation[i] >= 0) (validation ? split.validation : split.train).push_back(i);
  }
  return split;
}

SequencePairs correspondences(const Dataset& d, const CorrespondenceParams& params) {
  return linked_sequences(d, params, true);
}

}  // namespace segmap::dataset
