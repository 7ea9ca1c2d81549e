#pragma once
// LiDAR odometry for robots without an odometry source: each scan registered
// against a local map by ICP (the design of KISS-ICP, Vizzo et al. 2023):
// constant-velocity prediction, an adaptive correspondence threshold learned
// from how wrong the prediction was, a Geman-McClure robust kernel, and a
// voxel hash map of at most N points per voxel that follows the robot.
// One change: where a map voxel's points are planar the residual is measured
// along the plane's normal (point-to-plane). Point-to-point residuals on
// smooth ground pull each scan's rings onto the previous scan's, which are
// fixed to the sensor: on the simulator's ground that held the estimate back
// to a quarter of the true motion.
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "core/common/flat_hash_map.hpp"
#include "core/common/point_cloud.hpp"

namespace segmap {

struct IcpOdometryParams {
  double max_range_m = 100.0;     // returns beyond are dropped; also the map's radius
  double min_range_m = 3.0;       // returns from the robot itself
  double voxel_size_m = 1.0;      // map voxel (KISS-ICP: max_range / 100)
  int max_points_per_voxel = 20;
  double initial_threshold_m = 2.0;  // correspondence threshold until the motion model is learned
  double min_motion_m = 0.1;         // prediction errors below this teach the threshold nothing
  int max_iterations = 500;
  double convergence = 1e-4;         // |dx| of a Gauss-Newton step
  size_t min_points = 100;           // fewer usable returns: the scan is skipped
  bool IsValid(std::string* error) const;
};

struct IcpFrame {
  bool registered = false;   // false: skipped (the pose is the prediction, the map unchanged)
  std::string skipped_because;
  Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();  // sensor in the odometry frame
  size_t source_points = 0, correspondences = 0;
  int iterations = 0;
  double threshold_m = 0.0;
};

class IcpOdometry {
 public:
  explicit IcpOdometry(const IcpOdometryParams& params);

  // Registers one scan (sensor frame) and returns its pose. Bad scans (too
  // few finite returns in range, or a registration that does not converge
  // to a finite pose) are skipped and counted; the pose then follows the
  // constant-velocity prediction and nothing enters the map.
  const IcpFrame& register_frame(const PointCloud& scan);

  const std::vector<Eigen::Isometry3d>& poses() const { return poses_; }
  size_t skipped() const { return skipped_; }

 private:
  struct Voxel {
    Eigen::Vector3f points[32];
    int count = 0;
    uint32_t normal_stamp = 0;  // map update the normal was estimated after (0: never)
    bool planar = false;
    Eigen::Vector3f normal = Eigen::Vector3f::UnitZ();
  };
  uint64_t key_of(const Eigen::Vector3f& p) const;
  void add_to_map(const std::vector<Eigen::Vector3f>& world);
  void remove_far_voxels(const Eigen::Vector3d& centre);
  // Nearest map point within the 27 voxels around p and within sqrt(max_d2); false if none.
  bool nearest(const Eigen::Vector3f& p, float max_d2, Eigen::Vector3f* q, float* d2, uint32_t* voxel) const;
  // The plane through the points of a voxel and its 26 neighbours (one
  // voxel's points can be a single scan line), re-estimated after map updates.
  const Voxel& with_normal(uint32_t voxel);
  double adaptive_threshold() const;
  // The steps of register_frame.
  Eigen::Isometry3d predict() const;
  void preprocess(const PointCloud& scan);  // -> cropped_
  void voxelize();                          // -> frame_points_, source_
  bool align(Eigen::Isometry3d* T, double sigma);
  void learn_threshold(const Eigen::Isometry3d& prediction, const Eigen::Isometry3d& T);
  // The scan registered at T enters the map (trim: voxels beyond the range leave it).
  const IcpFrame& update(const Eigen::Isometry3d& T, bool trim);
  // The scan is not registered: the pose follows the prediction.
  const IcpFrame& skip(const Eigen::Isometry3d& prediction, std::string why);

  IcpOdometryParams params_;
  FlatHashMap index_{1 << 16};
  std::vector<Voxel> voxels_;
  std::vector<uint64_t> voxel_keys_;
  std::vector<uint32_t> free_;
  size_t map_points_ = 0;
  uint32_t map_stamp_ = 0;  // counts map updates
  std::vector<Eigen::Isometry3d> poses_;
  double model_sse_ = 0.0;
  size_t model_samples_ = 0;
  size_t skipped_ = 0;
  IcpFrame frame_;
  // Reused per scan: no allocation after warm-up.
  std::vector<Eigen::Vector3f> cropped_, frame_points_, source_, moved_;
};

}  // namespace segmap
