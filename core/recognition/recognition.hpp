#pragma once
// Geometric verification of candidate matches (reference §9.3-9.7): two
// matches are consistent when they preserve the distance between their
// centroids within `resolution`; a set of pairwise consistent matches of at
// least `min_cluster_size` is a recognition, and its rigid transform maps the
// source (local) centroids onto the target (map) centroids.
#include <cstdint>
#include <string>
#include <unordered_map>
#include <vector>

#include <Eigen/Geometry>

#include "core/segmentation/incremental_segmenter.hpp"

namespace segmap {

struct Match {
  SegmentId source = 0, target = 0;
  Eigen::Vector3f source_centroid = Eigen::Vector3f::Zero();
  Eigen::Vector3f target_centroid = Eigen::Vector3f::Zero();
};

struct RecognizerParams {
  enum class Kind { kGreedy, kPartitioned, kIncremental };
  Kind kind = Kind::kIncremental;  // the paper's large-scale choice
  double resolution_m = 0.6;       // reference CNN config
  int min_cluster_size = 7;        // paper (reference yaml: 6)
  double local_map_radius_m = 50;  // partitions are 2 x radius wide
  double max_consistency_distance_for_caching_m = 10.0;
  bool IsValid(std::string* error) const;
};

struct Recognition {
  std::vector<Match> matches;
  Eigen::Isometry3d transform = Eigen::Isometry3d::Identity();  // target ~= transform * source
};

// | |a_i - a_j| - |b_i - b_j| |
float consistency_distance(const Match& a, const Match& b);

// Least-squares rigid transform (no scale) taking source onto target centroids.
Eigen::Isometry3d estimate_transform(const std::vector<Match>& matches);

// An undirected graph over matches; adjacency in edge insertion order.
struct ConsistencyGraph {
  explicit ConsistencyGraph(size_t n = 0) : adjacency(n) {}
  std::vector<std::vector<uint32_t>> adjacency;
  void add_edge(uint32_t a, uint32_t b) {
    adjacency[a].push_back(b);
    adjacency[b].push_back(a);
  }
};

// One maximum clique of at least min_size vertices (empty if none): the exact
// search of Pattabiraman et al., visiting vertices in degeneracy order, with
// the reference's tie-breaking (reference §14.3).
std::vector<uint32_t> find_maximum_clique(const ConsistencyGraph& graph, size_t min_size);

// Matches bucketed by their target x-y into square cells (z ignored); cells
// row-major with row = y index, column = x index, from the minimum corner.
struct MatchPartition {
  int width = 0, height = 0;
  std::vector<std::vector<size_t>> cells;  // [row * width + column] -> match indices in input order
  const std::vector<size_t>& at(int row, int column) const { return cells[static_cast<size_t>(row) * width + column]; }
};
MatchPartition partition_matches(const std::vector<Match>& matches, double cell_size);

// PCL-style greedy grouping: every untaken match seeds a set, others join when
// consistent with all members; sets of min size are kept after a rigid fit
// whose residuals stay within the resolution. Several recognitions, in order.
std::vector<Recognition> recognize_greedy(const std::vector<Match>& matches, const RecognizerParams& p);

// Maximum clique over consistency tests limited to neighbouring partitions.
std::vector<Recognition> recognize_partitioned(const std::vector<Match>& matches, const RecognizerParams& p);

// The incremental recognizer (reference §9.7): consistency tests between
// matches seen in earlier calls are cached (until a centroid moved by half the
// caching distance), new matches are tested against cached ones nearby.
class IncrementalRecognizer {
 public:
  explicit IncrementalRecognizer(const RecognizerParams& p);
  std::vector<Recognition> recognize(const std::vector<Match>& matches);

 private:
  struct Cached {
    Match match;
    std::vector<uint32_t> consistent;  // slots within the caching distance
    bool used = false;
  };
  RecognizerParams params_;
  std::vector<Cached> slots_;
  std::vector<uint32_t> free_;
  std::unordered_map<uint64_t, uint32_t> slot_of_;  // (source, target) -> slot
};

// Dispatches on params.kind; keeps the incremental recognizer's cache.
class Recognizer {
 public:
  explicit Recognizer(const RecognizerParams& p) : params_(p), incremental_(p) {}
  std::vector<Recognition> recognize(const std::vector<Match>& matches);

 private:
  RecognizerParams params_;
  IncrementalRecognizer incremental_;
};

}  // namespace segmap
