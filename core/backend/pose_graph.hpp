#pragma once
// The multi-robot pose graph (Ceres): per-robot keyframe poses (translation +
// unit quaternion), odometry edges between consecutive keyframes, and
// loop-closure / inter-robot edges from recognitions under a Cauchy loss.
// Robots start in unknown relative frames: a robot joins the optimised
// component (robot 0's frame is the world) with its first closure to it.
#include <map>
#include <string>
#include <vector>

#include <Eigen/Geometry>

namespace segmap {

struct BackendParams {
  // Standard deviations: translation (m) and rotation (rad), as the reference's noise models.
  double odometry_sigma_translation_m = 0.5, odometry_sigma_rotation_rad = 0.015;
  double closure_sigma_translation_m = 0.05, closure_sigma_rotation_rad = 0.015;
  double cauchy_scale = 1.0;
  int max_iterations = 50;
  double max_solver_time_s = 1.0;  // the bounded budget of one incremental optimisation
  // The solver's unknowns: every keyframe_stride-th keyframe of a robot, its
  // first and last, and every closure's, joined by their odometry composed
  // (sigmas grown by the square root of the keyframes spanned); the keyframes
  // between follow their two neighbours' solution along the odometry. Every
  // scan is a keyframe, so a 10 Hz route's graph shrinks about this many
  // times and a closure costs as much less; on the five-robot KITTI 00 run
  // the trajectories stay within 2 cm of the full solve's ATE
  // (perf_latency). 1: every keyframe is solved for.
  int keyframe_stride = 10;
  bool IsValid(std::string* error) const;
};

struct NodeId {
  int robot = 0;
  size_t index = 0;  // keyframe index of that robot
  bool operator<(const NodeId& o) const { return robot != o.robot ? robot < o.robot : index < o.index; }
};

struct Closure {
  NodeId a, b;
  Eigen::Isometry3d a_T_b = Eigen::Isometry3d::Identity();  // pose of b in a's keyframe
};

class PoseGraph {
 public:
  explicit PoseGraph(const BackendParams& params = {}) : params_(params) {}

  // Appends a keyframe of `robot` at its odometry pose (robot's own frame).
  NodeId add_keyframe(int robot, double time, const Eigen::Isometry3d& odometry);
  // A closure between two keyframes; links robots. Returns false if it refers to unknown nodes.
  bool add_closure(const Closure& c);
  // Optimises the component linked to robot 0 (and each other component on its own).
  void optimise();
  // Takes the poses of `optimised`, a copy of this graph optimised elsewhere
  // (another thread) while this one went on: its keyframes get their
  // optimised poses, keyframes added since are chained on by odometry.
  // Refused (false, nothing changes) if components were linked since the
  // copy: its frames would undo the link; optimise a new copy instead.
  bool adopt(const PoseGraph& optimised);

  // Current estimate of a keyframe in the world frame of its component.
  Eigen::Isometry3d pose(const NodeId& n) const;
  bool linked(int robot_a, int robot_b) const { return component(robot_a) == component(robot_b); }
  size_t keyframes(int robot) const;
  double time(const NodeId& n) const;
  // The odometry pose a keyframe was added with.
  const Eigen::Isometry3d& odometry(const NodeId& n) const { return nodes_.at(n.robot).at(n.index).odometry; }
  // The keyframe of `robot` nearest in time to t.
  NodeId nearest(int robot, double t) const;
  const std::vector<Closure>& closures() const { return closures_; }
  std::vector<int> robots() const;

  // The whole graph as bytes (part of the map file) and back.
  void serialize(class ByteWriter* w) const;
  bool deserialize(class ByteReader* r);

 private:
  struct Node {
    double time;
    Eigen::Isometry3d odometry;
    double t[3];
    double q[4];  // x y z w (Eigen order); read through pose(), which normalises: the
                  // solver leaves it unit only to rounding, and chaining unnormalised
                  // rotations bent whole trajectories (KITTI 00, five robots)
  };
  int component(int robot) const;
  void set(Node& n, const Eigen::Isometry3d& T);
  // Per robot, the keyframes optimise() solves for, ascending (keyframe_stride).
  std::map<int, std::vector<size_t>> solved_keyframes() const;
  // The keyframes between two solved ones, from both along the odometry.
  void interpolate(int robot, size_t a, size_t b);

  BackendParams params_;
  std::map<int, std::vector<Node>> nodes_;
  std::vector<Closure> closures_;
  std::map<int, int> parent_;  // union-find over robots (components)
};

}  // namespace segmap
