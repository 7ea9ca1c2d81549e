// Training data from a user's own recordings, without labels (dataset.hpp:
// build_unlabelled): classes from merges and from overlap under the poses.
#include <cmath>
#include <map>
#include <numeric>

#include "tools/dataset/dataset.hpp"
#include "tools/dataset/last_views.hpp"
#include "tools/dataset/sequences.hpp"

namespace segmap::dataset {
namespace {

// One run through the front end on its poses; appends its views (object 0)
// and the pairs of sequence numbers whose segments merged.
Status describe_run(const std::string& input, const io::RecordingTopics& topics, uint16_t run,
                    const UnlabelledParams& params, Dataset* out, std::vector<std::pair<uint32_t, uint32_t>>* merged,
                    UnlabelledReport* report, const std::function<void(size_t, size_t)>& progress) {
  auto rec = io::open_recording(input, topics);
  if (!rec) return Error{rec.error()};
  const std::vector<Eigen::Isometry3d>& poses = rec->poses.empty() ? rec->odometry : rec->poses;
  if (poses.size() != rec->size())
    return Error{input + ": training data without labels needs poses (poses.txt, odometry.txt or a recording's odometry)"};
  FrontEnd fe(params.build.front_end, run);
  RunSequences sequences(*out, run, params.build.min_points);
  for (size_t i = 0; i < rec->size(); ++i) {
    auto scan = io::read_scan(*rec, i);
    if (!scan) return Error{scan.error()};
    const FrameResult& r = fe.process(*scan, StampedPose{rec->times[i], poses[i]});
    for (const DescribedView& d : r.described) {
      std::optional<Observation> o = sequences.view(fe, d);
      if (!o) continue;
      o->semantic = kUnknownSemantic;
      out->observations.push_back(std::move(*o));
    }
    if (progress) progress(i + 1, rec->size());
  }
  report->scans += rec->size();
  for (const auto& [id, seg] : fe.history().segments()) {
    if (seg.merged_into == kNoId) continue;
    const auto a = sequences.sequence_of(id), b = sequences.sequence_of(seg.merged_into);
    if (a && b) merged->emplace_back(*a, *b);
  }
  out->sources.resize(std::max<size_t>(out->sources.size(), run + 1u));
  out->sources[run] = input;
  return Status::Ok();
}

}  // namespace

bool UnlabelledParams::IsValid(std::string* error) const {
  if (!build.front_end.description.keep_view_points) { *error = "the dataset needs the views' points (keep_view_points)"; return false; }
  if (!correspondence.IsValid(error)) return false;
  if (min_class_views < 2) { *error = "min_class_views must be at least 2"; return false; }
  return true;
}

Status build_unlabelled(const std::vector<std::string>& inputs, const io::RecordingTopics& topics,
                        const UnlabelledParams& params, Dataset* out, UnlabelledReport* report,
                        const std::function<void(size_t, size_t, size_t)>& progress) {
  std::string why;
  if (!params.IsValid(&why)) return Error{"dataset: " + why};
  UnlabelledReport local;
  if (!report) report = &local;
  *report = {};
  std::vector<std::pair<uint32_t, uint32_t>> merged;
  for (size_t r = 0; r < inputs.size(); ++r) {
    const auto run = static_cast<uint16_t>(out->sources.size());
    Status s = describe_run(inputs[r], topics, run, params, out, &merged, report, [&](size_t i, size_t n) {
      if (progress) progress(r, i, n);
    });
    if (!s) return s;
  }
  std::stable_sort(out->observations.begin(), out->observations.end(),
                   [](const Observation& a, const Observation& b) { return a.sequence < b.sequence; });

  LastViews views(*out, params.correspondence);
  const auto& seqs = views.sequences();
  report->sequences = seqs.size();
  std::map<uint32_t, size_t> index_of;  // sequence number -> index into seqs
  for (size_t s = 0; s < seqs.size(); ++s) index_of[views.last(s).sequence] = s;
  std::vector<size_t> parent(seqs.size());
  std::iota(parent.begin(), parent.end(), size_t{0});
  for (auto [a, b] : merged) {
    parent[root(parent, index_of.at(a))] = root(parent, index_of.at(b));
    ++report->merges;
  }
  // Candidates: last views whose centroids share or neighbour a cell as wide
  // as the largest centroid distance.
  const double cell = params.correspondence.max_centroid_distance_m;
  const auto cell_of = [&](size_t s, int dx, int dy) {
    const Eigen::Vector3f& c = views.last(s).centroid;
    const auto x = static_cast<int64_t>(std::floor(c.x() / cell)) + dx;
    const auto y = static_cast<int64_t>(std::floor(c.y() / cell)) + dy;
    return static_cast<uint64_t>(x & 0xFFFFFFFF) | (static_cast<uint64_t>(y & 0xFFFFFFFF) << 32);
  };
  std::map<uint64_t, std::vector<size_t>> by_cell;
  for (size_t s = 0; s < seqs.size(); ++s) by_cell[cell_of(s, 0, 0)].push_back(s);
  for (size_t a = 0; a < seqs.size(); ++a)
    for (int dx = -1; dx <= 1; ++dx)
      for (int dy = -1; dy <= 1; ++dy) {
        auto it = by_cell.find(cell_of(a, dx, dy));
        if (it == by_cell.end()) continue;
        for (size_t b : it->second) {
          if (b <= a || !views.correspond(a, b)) continue;
          parent[root(parent, a)] = root(parent, b);
          ++report->overlaps;
          report->across_passes += views.other_passes(a, b);
        }
      }

  // Classes: groups of enough views, numbered above the objects already there.
  uint32_t next = 1;
  for (const auto& o : out->observations) next = std::max(next, o.object + 1);
  std::map<size_t, std::vector<size_t>> members;  // root -> its sequences
  for (size_t s = 0; s < seqs.size(); ++s) members[root(parent, s)].push_back(s);
  std::map<size_t, uint32_t> object_of;
  for (const auto& [g, list] : members) {
    size_t views_in_class = 0;
    for (size_t m : list) views_in_class += seqs[m].second - seqs[m].first;
    if (views_in_class < params.min_class_views) continue;
    object_of[g] = next++;
    ++report->classes;
    bool across = false;
    for (size_t i = 1; i < list.size() && !across; ++i) across = views.other_passes(list[0], list[i]);
    report->classes_across_passes += across;
  }
  for (const auto& [g, object] : object_of)
    for (size_t m : members[g])
      for (size_t i = seqs[m].first; i < seqs[m].second; ++i) out->observations[i].object = object;
  return Status::Ok();
}

}  // namespace segmap::dataset
