#pragma once
// The test behind every correspondence of two sequences (reference §12.2, as
// CorrespondenceParams says): other passes, last views' centroids close, and
// each last view covering enough of the other. A sequence's last-view index
// is made when it is first compared and kept, since a sequence meets many.
#include <memory>
#include <vector>

#include "tools/dataset/dataset.hpp"
#include "tools/dataset/point_index.hpp"

namespace segmap::dataset {

class LastViews {
 public:
  LastViews(const Dataset& d, const CorrespondenceParams& params)
      : d_(d), params_(params), seqs_(sequence_ranges(d)), index_(seqs_.size()) {}

  const std::vector<std::pair<size_t, size_t>>& sequences() const { return seqs_; }
  const Observation& last(size_t s) const { return d_.observations[seqs_[s].second - 1]; }

  // Different runs, or one run more than min_gap_s apart.
  bool other_passes(size_t a, size_t b) const {
    const Observation &a0 = d_.observations[seqs_[a].first], &b0 = d_.observations[seqs_[b].first];
    return a0.run != b0.run || last(a).time + params_.min_gap_s < b0.time || last(b).time + params_.min_gap_s < a0.time;
  }

  bool correspond(size_t a, size_t b) {
    const Observation &al = last(a), &bl = last(b);
    if (!((al.centroid - bl.centroid).norm() <= params_.max_centroid_distance_m)) return false;
    if (params_.min_overlap <= 0) return true;
    const float r = static_cast<float>(params_.overlap_radius_m);
    return index(b).fraction_within(al.points, r) >= params_.min_overlap &&
           index(a).fraction_within(bl.points, r) >= params_.min_overlap;
  }

 private:
  const PointIndex& index(size_t s) {
    if (!index_[s]) index_[s] = std::make_unique<PointIndex>(last(s).points, static_cast<float>(params_.overlap_radius_m));
    return *index_[s];
  }
  const Dataset& d_;
  CorrespondenceParams params_;
  std::vector<std::pair<size_t, size_t>> seqs_;
  std::vector<std::unique_ptr<PointIndex>> index_;
};

}  // namespace segmap::dataset
