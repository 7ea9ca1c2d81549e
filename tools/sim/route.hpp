#pragma once
// The route the simulated robots drive: a trajectory file (KITTI camera poses
// or TUM) or a built-in procedural loop, as planar z-up vehicle poses.
//
// Convention. Vehicle and world frames are z up, x forward, y left (as the
// Velodyne frame). KITTI poses are of the left camera (x right, y down,
// z forward) in the first camera frame; with M the vehicle -> camera axes
// (x_c = -y_v, y_c = -z_v, z_c = x_v) a camera pose P becomes M^T P M. Only the
// position in x-y and the heading are kept from the route: the simulator puts
// the vehicle on its own terrain (height, pitch and roll come from it).
#include <string>
#include <vector>

#include <Eigen/Core>

#include "core/common/result.hpp"

namespace segmap::sim {

struct RouteSample {
  Eigen::Vector2d xy = Eigen::Vector2d::Zero();
  double yaw = 0.0;   // heading, radians
  double time = 0.0;  // seconds since the route's start
};

struct Route {
  std::string name;
  std::vector<RouteSample> samples;  // one per frame
};

// "loop:N" (or "loop:N:LAPS") for the built-in route, else a KITTI poses file (12 numbers a line)
// or a TUM file (8). A KITTI file's times come from <stem>_times.txt beside it
// when present (KITTI_00_gt.txt -> KITTI_00_gt_times.txt), else 10 Hz.
Result<Route> load_route(const std::string& spec);

// N frames at 10 Hz (0.8 m apart) driving `laps` laps of a rounded rectangle
// (perimeter at least 150 m); the default 1.25 makes the last quarter revisit
// the start, more laps make several robots of one run share streets.
Route loop_route(int frames, double laps = 1.25);

// The route sampled at `rate_hz` (a sensor's scan rate) over the same span of
// time: positions interpolated linearly, headings the short way round. A route
// within 10 % of that rate comes back unchanged (KITTI's recorded 9.65 Hz is
// the HDL-64E's 10 Hz: one scan per recorded pose).
Route resample_route(const Route& route, double rate_hz);

}  // namespace segmap::sim
