#pragma once
// How a build turns a run's front end into sequences, shared by the labelled
// and the unlabelled builds: each segment id of the run is one sequence
// (numbered after those already in the dataset), a described view one
// observation; and the union-find root by which sequences join into classes.
#include <algorithm>
#include <map>
#include <optional>
#include <vector>

#include "core/pipeline/front_end.hpp"
#include "tools/dataset/dataset.hpp"

namespace segmap::dataset {

class RunSequences {
 public:
  RunSequences(const Dataset& d, uint16_t run, size_t min_points) : run_(run), min_points_(min_points) {
    for (const auto& o : d.observations) next_ = std::max(next_, o.sequence + 1);
  }

  // The observation of a view the front end described (object 0, semantic
  // other), or none when the view is gone or smaller than min_points.
  std::optional<Observation> view(const FrontEnd& fe, const DescribedView& d) {
    const Segment* seg = fe.history().find(d.id);
    if (seg == nullptr || d.view_index >= seg->views.size()) return std::nullopt;
    const SegmentView& v = seg->views[d.view_index];
    if (v.points.size() < min_points_) return std::nullopt;
    auto [it, fresh] = sequence_of_.try_emplace(d.id, next_);
    if (fresh) ++next_;
    Observation o;
    o.sequence = it->second;
    o.view = static_cast<uint32_t>(d.view_index);
    o.run = run_;
    o.time = v.time;
    o.centroid = v.centroid;
    o.points = v.points;
    return o;
  }

  // The sequence of a segment id of this run, if one of its views was kept.
  std::optional<uint32_t> sequence_of(SegmentId id) const {
    auto it = sequence_of_.find(id);
    return it == sequence_of_.end() ? std::nullopt : std::optional<uint32_t>(it->second);
  }

 private:
  uint16_t run_;
  size_t min_points_;
  uint32_t next_ = 0;
  std::map<SegmentId, uint32_t> sequence_of_;
};

inline size_t root(std::vector<size_t>& parent, size_t x) {
  while (parent[x] != x) x = parent[x] = parent[parent[x]];
  return x;
}

}  // namespace segmap::dataset
