#pragma once
// The target (global) segment map (reference §5.3-5.4, §9.2): per segment id
// its latest, most complete view's centroid, descriptor, class, robot and
// time; duplicates merged; k nearest neighbours in descriptor space by FLANN.
// Centroids are in the frame of the robot that observed the segment (robots
// start in unknown relative frames); the localizer relates frames.
#include <map>
#include <memory>
#include <set>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "core/segmentation/incremental_segmenter.hpp"

namespace segmap {

struct MatchingParams {
  int knn = 40;                          // paper (reference CNN config: 25)
  int min_map_segments = 50;             // no matching below this map size
  double min_time_between_segments_s = 60.0;  // same-robot matches must be this far apart in time
  double duplicate_distance_m = 2.0;     // reference CNN config
  bool exclude_vehicles = true;          // class 1 (car) segments are neither queried nor indexed
  bool IsValid(std::string* error) const;
};

inline constexpr int kSemanticVehicle = 1;

struct MapSegment {
  SegmentId id = 0;
  int robot = 0;
  double time = 0.0;
  Eigen::Vector3f centroid = Eigen::Vector3f::Zero();
  std::vector<float> descriptor;
  int semantic = 0;  // 0 other, 1 vehicle, 2 building (when known)
  size_t points = 0;
};

struct Neighbour {
  SegmentId id;
  float squared_distance;
};

class TargetMap {
 public:
  explicit TargetMap(const MatchingParams& params);
  ~TargetMap();
  TargetMap(TargetMap&&) noexcept;
  TargetMap& operator=(TargetMap&&) noexcept;

  // Insert or replace by id (the latest view wins); erase merged-away ids.
  void upsert(const MapSegment& s);
  void erase(SegmentId id);
  // The reference's duplicate filter: segments closer than the threshold on the
  // same robot are one; the older geometry stays, the newer descriptor wins.
  // Returns the ids removed. After it no two segments of one robot are that
  // close, so it looks only at pairs with a segment upserted since: the same
  // result as comparing every pair, at the cost of the robots that changed.
  std::vector<SegmentId> filter_duplicates();
  // Up to k nearest neighbours of a descriptor (ascending distance).
  void knn(const std::vector<float>& descriptor, int k, std::vector<Neighbour>* out) const;

  size_t size() const { return segments_.size(); }
  const MapSegment* find(SegmentId id) const;
  const std::map<SegmentId, MapSegment>& segments() const { return segments_; }

 private:
  void rebuild() const;
  MatchingParams params_;
  std::map<SegmentId, MapSegment> segments_;
  std::set<SegmentId> touched_;  // upserted since the last filter_duplicates
  // The kNN index: built lazily, then kept while changes are few (see the .cpp).
  struct Index;
  mutable std::unique_ptr<Index> index_;
};

}  // namespace segmap
