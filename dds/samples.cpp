#include "dds/samples.hpp"

namespace segmap::wire {

void SampleThinning::apply(SegmentBatch* batch) {
  for (const auto& m : batch->merges) sent_points_.erase(m.before);
  for (auto& v : batch->described) {
    if (v.sample.empty()) continue;
    auto it = sent_points_.find(v.id);
    if (it == sent_points_.end() || v.points >= 2 * it->second) {
      sent_points_[v.id] = v.points;
    } else {
      v.sample.clear();
      v.sample.shrink_to_fit();
    }
  }
  // Gone after this batch (a view of one in it, if any, came before).
  for (const auto& m : batch->merges) sent_points_.erase(m.before);
  for (SegmentId id : batch->retired) sent_points_.erase(id);
}

void SampleCache::fill(SegmentBatch* batch) {
  for (const auto& m : batch->merges) last_.erase(m.before);
  for (auto& v : batch->described) {
    if (!v.sample.empty()) {
      last_[v.id] = v.sample;
    } else if (auto it = last_.find(v.id); it != last_.end()) {
      v.sample = it->second;
    }
  }
  // Gone after this batch (a view of one in it, if any, came before).
  for (const auto& m : batch->merges) last_.erase(m.before);
  for (SegmentId id : batch->retired) last_.erase(id);
}

}  // namespace segmap::wire
