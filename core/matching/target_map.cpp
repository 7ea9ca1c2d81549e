#include "core/matching/target_map.hpp"

#include <flann/flann.hpp>

#include <algorithm>
#include <set>

namespace segmap {

bool MatchingParams::IsValid(std::string* error) const {
  if (knn < 1 || knn > 1000) { *error = "matching.knn: must be in [1, 1000]"; return false; }
  if (min_map_segments < 0) { *error = "matching.min_map_segments: must be >= 0"; return false; }
  if (!(min_time_between_segments_s >= 0)) { *error = "matching.min_time_between_segments_s: must be >= 0"; return false; }
  if (!(duplicate_distance_m >= 0)) { *error = "matching.duplicate_distance_m: must be >= 0"; return false; }
  return true;
}

// The built index covers the map as it was at the last rebuild; segments
// changed since are searched linearly ("pending") and their old rows skipped
// ("stale"), until they are a tenth of the map: then it is rebuilt.
struct TargetMap::Index {
  int dim = 0;
  std::vector<float> rows;            // row-major descriptors
  std::vector<SegmentId> ids;
  std::unique_ptr<flann::Index<flann::L2<float>>> flann;
  std::map<SegmentId, size_t> row_of;  // id -> row in the built index
  std::set<SegmentId> stale, pending;
};

TargetMap::TargetMap(const MatchingParams& params) : params_(params) {}
TargetMap::~TargetMap() = default;
TargetMap::TargetMap(TargetMap&&) noexcept = default;
TargetMap& TargetMap::operator=(TargetMap&&) noexcept = default;

void TargetMap::upsert(const MapSegment& s) {
  segments_[s.id] = s;
  touched_.insert(s.id);
  if (index_) {
    if (index_->row_of.count(s.id)) index_->stale.insert(s.id);
    index_->pending.insert(s.id);
  }
}

void TargetMap::erase(SegmentId id) {
  touched_.erase(id);
  if (!segments_.erase(id) || !index_) return;
  if (index_->row_of.count(id)) index_->stale.insert(id);
  index_->pending.erase(id);
}

const MapSegment* TargetMap::find(SegmentId id) const {
  auto it = segments_.find(id);
  return it == segments_.end() ? nullptr : &it->second;
}

std::vector<SegmentId> TargetMap::filter_duplicates() {
  if (params_.duplicate_distance_m <= 0) touched_.clear();
  if (segments_.size() <= 2 || touched_.empty()) return {};
  // Same-robot segments only: other robots' centroids are in other frames.
  // Two untouched segments are farther apart than the distance (the last
  // call left none closer, and neither moved), so only robots with a touched
  // segment are visited, and in them only pairs with a touched one.
  const float d2 = static_cast<float>(params_.duplicate_distance_m * params_.duplicate_distance_m);
  std::vector<SegmentId> remove;
  std::set<int> robots_touched;
  for (SegmentId id : touched_) robots_touched.insert(segments_.at(id).robot);
  std::map<int, std::vector<const MapSegment*>> by_robot;
  for (const auto& [id, s] : segments_)
    if (robots_touched.count(s.robot)) by_robot[s.robot].push_back(&s);
  for (auto& [robot, list] : by_robot) {
    std::sort(list.begin(), list.end(), [](const MapSegment* a, const MapSegment* b) { return a->time < b->time; });
    std::vector<bool> gone(list.size(), false), touched(list.size(), false);
    std::vector<size_t> touched_at;  // ascending
    for (size_t i = 0; i < list.size(); ++i)
      if (touched_.count(list[i]->id)) touched[i] = true, touched_at.push_back(i);
    for (size_t i = 0; i < list.size(); ++i) {
      if (gone[i]) continue;
      // The j after i: every one when i is touched, else the touched ones.
      const size_t first =
          touched[i] ? 0 : static_cast<size_t>(std::upper_bound(touched_at.begin(), touched_at.end(), i) - touched_at.begin());
      const size_t count = touched[i] ? list.size() - i - 1 : touched_at.size() - first;
      for (size_t c = 0; c < count; ++c) {
        const size_t j = touched[i] ? i + 1 + c : touched_at[first + c];
        if (gone[j] || (list[i]->centroid - list[j]->centroid).squaredNorm() > d2) continue;
        // Keep the older geometry (i), with the newer description.
        MapSegment& keep = segments_[list[i]->id];
        keep.descriptor = list[j]->descriptor;
        keep.semantic = list[j]->semantic;
        if (index_) {
          if (index_->row_of.count(keep.id)) index_->stale.insert(keep.id);
          index_->pending.insert(keep.id);
        }
        gone[j] = true;
        remove.push_back(list[j]->id);
      }
    }
  }
  touched_.clear();
  for (SegmentId id : remove) erase(id);
  return remove;
}

void TargetMap::rebuild() const {
  if (index_ && index_->stale.size() + index_->pending.size() <= std::max<size_t>(256, segments_.size() / 10)) return;
  index_ = std::make_unique<Index>();
  for (const auto& [id, s] : segments_) {
    if (s.descriptor.empty() || (params_.exclude_vehicles && s.semantic == kSemanticVehicle)) continue;
    if (index_->dim == 0) index_->dim = static_cast<int>(s.descriptor.size());
    if (static_cast<int>(s.descriptor.size()) != index_->dim) continue;
    index_->row_of[id] = index_->ids.size();
    index_->rows.insert(index_->rows.end(), s.descriptor.begin(), s.descriptor.end());
    index_->ids.push_back(id);
  }
  if (index_->ids.empty()) return;
  flann::Matrix<float> data(index_->rows.data(), index_->ids.size(), static_cast<size_t>(index_->dim));
  // Exact search throughout. At 7 dimensions (eigen features) a kd-tree wins;
  // at 64 (CNN) brute force beats an exact kd-tree from ~10k rows on
  // (../shared/docs/performance-notes.md), and linear search is best below 2k rows.
  if (index_->dim <= 16 && index_->ids.size() > 2000)
    index_->flann = std::make_unique<flann::Index<flann::L2<float>>>(data, flann::KDTreeSingleIndexParams(10));
  else
    index_->flann = std::make_unique<flann::Index<flann::L2<float>>>(data, flann::LinearIndexParams());
  index_->flann->buildIndex();
}

void TargetMap::knn(const std::vector<float>& descriptor, int k, std::vector<Neighbour>* out) const {
  out->clear();
  rebuild();
  if (!index_ || k <= 0) return;
  const Index& ix = *index_;
  if (ix.dim != 0 && static_cast<int>(descriptor.size()) != ix.dim) return;
  std::vector<Neighbour> found;
  if (ix.flann && !ix.ids.empty()) {
    // Ask for enough extra rows to make up for stale ones filtered out.
    const int want = std::min<int>(k + static_cast<int>(ix.stale.size()), static_cast<int>(ix.ids.size()));
    std::vector<float> q(descriptor);
    std::vector<int> idx(static_cast<size_t>(want));
    std::vector<float> dist(static_cast<size_t>(want));
    flann::Matrix<float> query(q.data(), 1, q.size());
    flann::Matrix<int> indices(idx.data(), 1, static_cast<size_t>(want));
    flann::Matrix<float> dists(dist.data(), 1, static_cast<size_t>(want));
    flann::SearchParams sp(flann::FLANN_CHECKS_UNLIMITED);
    sp.sorted = true;
    ix.flann->knnSearch(query, indices, dists, static_cast<size_t>(want), sp);
    for (int i = 0; i < want; ++i) {
      if (idx[i] < 0) continue;
      const SegmentId id = ix.ids[static_cast<size_t>(idx[i])];
      if (!ix.stale.count(id)) found.push_back({id, dist[i]});
    }
  }
  // Segments changed since the build, searched linearly.
  for (SegmentId id : ix.pending) {
    const MapSegment& s = segments_.at(id);
    if (s.descriptor.size() != descriptor.size() || (params_.exclude_vehicles && s.semantic == kSemanticVehicle)) continue;
    float d = 0;
    for (size_t j = 0; j < descriptor.size(); ++j) d += (s.descriptor[j] - descriptor[j]) * (s.descriptor[j] - descriptor[j]);
    found.push_back({id, d});
  }
  std::sort(found.begin(), found.end(), [](const Neighbour& a, const Neighbour& b) {
    return a.squared_distance != b.squared_distance ? a.squared_distance < b.squared_distance : a.id < b.id;
  });
  if (found.size() > static_cast<size_t>(k)) found.resize(static_cast<size_t>(k));
  *out = std::move(found);
}

}  // namespace segmap
