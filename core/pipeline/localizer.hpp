#pragma once
// The localization step (reference §9-10), shared by `segmap replay` and the
// daemon's localization thread: segment batches from the robots' front ends ->
// kNN candidates against the target map -> geometric verification -> closures
// in the pose graph -> the batch's segments into the map.
//
// Frames. A front end works in its robot's odometry frame. Here every segment
// is kept relative to the keyframe it was observed at, so its position in the
// world follows the pose graph: world = pose(keyframe) * local. Robots begin
// in their own frames (separate components) until a closure links them.
#include <array>
#include <cstdint>
#include <map>
#include <memory>
#include <optional>
#include <vector>

#include "core/backend/pose_graph.hpp"
#include "core/common/result.hpp"
#include "core/description/descriptor_identity.hpp"
#include "core/description/preprocess.hpp"
#include "core/io/map_file.hpp"
#include "core/matching/target_map.hpp"
#include "core/recognition/recognition.hpp"

namespace segmap {

struct LocalizerParams {
  MatchingParams matching;
  RecognizerParams recognition;
  BackendParams backend;
  // Per robot pair: a closure every so often, not one per scan. 0.5 s: 155
  // localizations, none false, on the five-robot KITTI 00 run where 1 s gave
  // 80 (docs/daemon.md, docs/backend.md).
  double min_time_between_localizations_s = 0.5;
  // ICP of the matched segments' points refines the centroid transform; kept
  // when at least this fraction of the source points ends within 0.3 m.
  double icp_min_inlier_fraction = 0.5;
  // Localize new sequences against a loaded map without extending it: no
  // closures, no new map segments.
  bool localization_only = false;
  // Leave the pose graph's optimisation to the caller (the daemon runs it on
  // its own thread: optimisation_job / adopt_optimisation) instead of
  // optimising inside process() after each closure.
  bool defer_optimisation = false;
  bool IsValid(std::string* error) const;
};

struct SegmentObservation {
  SegmentId id = 0;
  Eigen::Vector3f centroid = Eigen::Vector3f::Zero();  // odometry frame of the robot
  std::vector<float> descriptor;
  // The view's descriptor as aligned when `descriptor` is the mean over turns
  // (description.turns > 1): the decoder's input, for the view's own frame.
  // Empty: `descriptor` is that.
  std::vector<float> aligned_descriptor;
  int semantic = 0;
  size_t points = 0;
  std::vector<Eigen::Vector3f> sample;  // up to 256 of its points, odometry frame (ICP refinement)
  Alignment alignment;  // how the network input was made (odometry frame): decodes back to points
};

// What one scan of one robot hands to localization.
struct SegmentBatch {
  int robot = 0;
  double time = 0.0;
  Eigen::Isometry3d odometry = Eigen::Isometry3d::Identity();
  std::vector<SegmentObservation> described;  // views described in this scan
  std::vector<SegmentMerge> merges;
  std::vector<SegmentId> retired;
};

struct Localization {
  double time = 0.0;
  int source_robot = 0, target_robot = 0;
  size_t pairs = 0;
  NodeId a, b;  // target keyframe, source keyframe
  Eigen::Isometry3d a_T_b = Eigen::Isometry3d::Identity();
  Eigen::Isometry3d transform = Eigen::Isometry3d::Identity();  // target world <- source world (before optimising)
};

// How far an estimated relative pose lies from the truth; the one definition
// of a true localization (replay, the tools and the tests): within 1 m and 2 degrees.
inline constexpr double kTrueLocalizationM = 1.0, kTrueLocalizationDeg = 2.0;
struct PoseError {
  double translation_m = 0, rotation_deg = 0;
  bool is_true() const { return translation_m < kTrueLocalizationM && rotation_deg < kTrueLocalizationDeg; }
};
PoseError pose_error(const Eigen::Isometry3d& estimate, const Eigen::Isometry3d& truth);

// Where process() spent its time (the daemon's match/verify/optimise stages).
struct LocalizerTimes {
  double match_ms = 0, verify_ms = 0, optimise_ms = 0;
};

// Where the batches' views went on their way to a localization (counts since
// the start): what keeps localizations few, without ground truth.
struct LocalizerCounts {
  uint64_t batches = 0, views = 0;
  uint64_t views_vehicles = 0;    // not matched: called vehicles (matching.exclude_vehicles)
  uint64_t views_before_map = 0;  // not matched: the map was below matching.min_map_segments
  uint64_t candidates = 0;        // kNN matches handed to verification (after the time filter)
  uint64_t verifications = 0;     // (batch, target robot) pairs with candidates
  uint64_t recognitions = 0;      // of those, a consistent cluster of recognition.min_cluster_size or more
  uint64_t rate_limited = 0;      // recognitions dropped: the pair localized less than min_time_between_localizations_s ago
  uint64_t refined = 0, refinement_refused = 0;  // ICP refinement kept / below icp_min_inlier_fraction
  uint64_t local_map_refinements = 0, local_map_refined = 0;
  uint64_t localizations = 0;
  // Localizations by their number of consistent pairs: [min_cluster_size, +1, +2, +3, +4 and more].
  std::array<uint64_t, 5> by_pairs{};
};

class Localizer {
 public:
  // `descriptor`: what describes the batches this localizer gets (the
  // process's DescriptorModel::identity); recorded in saved maps and checked
  // against a loaded one's. Unknown (the default) takes a loaded map's.
  explicit Localizer(const LocalizerParams& params, DescriptorIdentity descriptor = {});
  const std::vector<Localization>& process(const SegmentBatch& batch);
  const LocalizerTimes& last_times() const { return times_; }
  const LocalizerCounts& counts() const { return counts_; }
  // defer_optimisation: closures added since the last job; a copy of the
  // graph to optimise elsewhere (clears the flag); its result back.
  bool optimisation_pending() const { return optimise_pending_; }
  PoseGraph optimisation_job();
  bool adopt_optimisation(const PoseGraph& optimised);
  // The thresholds it reads while running, from `p` (the daemon's SIGHUP):
  // matching, min_time_between_localizations_s, icp_min_inlier_fraction. The
  // caller changes only the keys the configuration schema marks live
  // (core/config/schema.hpp); the map, graph and recognizers keep theirs.
  void set_live_params(const LocalizerParams& p);

  const PoseGraph& graph() const { return graph_; }
  const TargetMap& map() const { return map_; }
  const std::vector<Localization>& all() const { return all_; }
  const DescriptorIdentity& descriptor() const { return descriptor_; }
  Eigen::Vector3f world_centroid(SegmentId id) const;

  // The target map and the pose graph, versioned and checksummed, written
  // atomically (temp file, fsync, rename, fsync of the folder).
  Status save(const std::string& path, size_t* bytes = nullptr) const;
  // Replaces the map and graph by a file's; on any error nothing changes.
  // A map whose descriptors another method or model file made is
  // refused (identity_mismatch); maps before version 4 record none and load.
  Status load(const std::string& path);
  // The bytes save() writes, and their inverse (`name` is used in errors):
  // the daemon serialises on the localization thread and writes elsewhere.
  // `streams`: a fleet server's stream positions, kept in the file beside
  // the map; streams() gives back those of the last deserialised one.
  std::string serialize(const std::vector<StreamPosition>& streams = {}) const;
  Status deserialize(const std::string& bytes, const std::string& name);
  const std::vector<StreamPosition>& streams() const { return streams_; }

  // What the decoder needs to rebuild a map segment in the world frame:
  // world point = world_T_odometry * (decoded voxel through the alignment).
  struct Decodable {
    SegmentId id = 0;
    int robot = 0, semantic = 0;
    const std::vector<float>* descriptor = nullptr;  // the decoder's input
    Alignment alignment;
    Eigen::Isometry3f world_T_odometry = Eigen::Isometry3f::Identity();
  };
  // Map segments that carry an alignment (maps written before version 2 do not).
  std::vector<Decodable> decodable() const;

 private:
  using Placed = SegmentPlacement;
  std::vector<Eigen::Vector3f> world_sample(const Placed& p) const;
  // The steps of process().
  void update_live_segments(const SegmentBatch& batch, NodeId here);
  std::map<int, std::vector<Match>> candidates_by_target(const SegmentBatch& batch) const;
  std::optional<Localization> verify(const SegmentBatch& batch, NodeId here, int target_robot,
                                     const std::vector<Match>& matches);
  void refine_on_local_maps(const SegmentBatch& batch, int target_robot, Eigen::Isometry3d* transform);
  bool close_loop(const Localization& loc);  // false: the graph refused the closure
  void extend_map(const SegmentBatch& batch);
  struct Source {
    SegmentObservation obs;
    Placed where;
    std::vector<Neighbour> neighbours;  // cached until re-described
  };

  LocalizerParams params_;
  DescriptorIdentity descriptor_;
  TargetMap map_;
  PoseGraph graph_;
  std::map<SegmentId, Placed> placed_;                    // map segments
  std::vector<StreamPosition> streams_;                   // of the map loaded
  std::map<int, std::map<SegmentId, Source>> sources_;    // per robot: segments of its local map
  std::map<std::pair<int, int>, std::unique_ptr<Recognizer>> recognizers_;
  std::map<std::pair<int, int>, double> last_localization_;
  std::vector<Localization> step_, all_;
  LocalizerTimes times_;
  LocalizerCounts counts_;
  bool optimise_pending_ = false;
};

}  // namespace segmap
