#pragma once
// The map file: the back end's state (the pose graph, the target map and where
// each map segment sits in the graph), in the shared envelope ("SEGMAPMP",
// versions 1 to 5, CRC-32; segmap/format/envelope.hpp). Snapshots, `segmap
// replay --save-map` and `segmap reconstruct` read and write it through here.
//
//   identity   what made the descriptors (version 4 on; unknown before)
//   graph      PoseGraph::serialize
//   u32 n, then n segments: id, robot, time, centroid, descriptor, semantic,
//              points, link keyframe, centroid and point sample relative to it,
//              alignment and local_T_odometry (version 2 on), the descriptor as
//              aligned when the map's is a mean over turns (version 3 on)
//   u32 n, then n streams (version 5 on): robot name, robot id, seq
#include <map>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "core/backend/pose_graph.hpp"
#include "core/common/result.hpp"
#include "core/description/descriptor_identity.hpp"
#include "core/description/preprocess.hpp"
#include "core/matching/target_map.hpp"

namespace segmap {

// Where a map segment sits in the pose graph, and what decodes it.
struct SegmentPlacement {
  NodeId link;
  Eigen::Vector3f local = Eigen::Vector3f::Zero();  // centroid relative to the link keyframe
  double time = 0.0;
  std::vector<Eigen::Vector3f> local_sample;        // relative to the link keyframe
  bool has_alignment = false;
  Alignment alignment;                              // odometry frame at the observation
  Eigen::Isometry3f local_T_odometry = Eigen::Isometry3f::Identity();
  std::vector<float> aligned_descriptor;            // with the alignment: what decodes (empty: the map's descriptor)
};

// How far a fleet server's map holds one edge robot's batch stream: its
// batches through `seq` are in it (docs/fleet.md: after a restart the server
// takes that robot's stream on from there, as the same robot).
struct StreamPosition {
  std::string robot;  // the robot's name on the wire
  int id = 0;         // its robot id in the pose graph
  uint64_t seq = 0;
  bool operator==(const StreamPosition&) const = default;
};

// What a map file holds. Construct it with the process's parameters (the
// graph's and the map's), then decode into it.
struct MapState {
  MapState(const BackendParams& backend, const MatchingParams& matching) : graph(backend), map(matching) {}
  DescriptorIdentity made_by;  // unknown in files before version 4
  PoseGraph graph;
  TargetMap map;
  std::map<SegmentId, SegmentPlacement> placed;  // one per map segment
  std::vector<StreamPosition> streams;           // empty unless a fleet server wrote it
};

std::string encode_map_file(const DescriptorIdentity& made_by, const PoseGraph& graph, const TargetMap& map,
                            const std::map<SegmentId, SegmentPlacement>& placed,
                            const std::vector<StreamPosition>& streams = {});
// Every value checked against the file's own extent and consistency (a
// descriptor of the size its identity names, links to existing keyframes, no
// trailing bytes); errors name `name` and the offset.
Status decode_map_file(const std::string& bytes, const std::string& name, MapState* out);
// What made the descriptors of a map file's bytes, after the envelope is
// checked: lets the daemon tell a map of another model from a damaged one.
Result<DescriptorIdentity> read_map_descriptor(const std::string& bytes, const std::string& name);

}  // namespace segmap
