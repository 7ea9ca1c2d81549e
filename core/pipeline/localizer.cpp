#include "core/pipeline/localizer.hpp"

#include <algorithm>

#include "core/recognition/refine.hpp"

namespace segmap {

bool LocalizerParams::IsValid(std::string* error) const {
  return matching.IsValid(error) && recognition.IsValid(error) && backend.IsValid(error);
}

Localizer::Localizer(const LocalizerParams& params) : params_(params), map_(params.matching), graph_(params.backend) {}

Eigen::Vector3f Localizer::world_centroid(SegmentId id) const {
  auto it = placed_.find(id);
  if (it == placed_.end()) return Eigen::Vector3f::Zero();
  return (graph_.pose(it->second.link) * it->second.local.cast<double>()).cast<float>();
}

std::vector<Eigen::Vector3f> Localizer::world_sample(const Placed& p) const {
  const Eigen::Isometry3f T = graph_.pose(p.link).cast<float>();
  std::vector<Eigen::Vector3f> out;
  out.reserve(p.local_sample.size());
  for (const auto& q : p.local_sample) out.push_back(T * q);
  return out;
}

const std::vector<Localization>& Localizer::process(const SegmentBatch& batch) {
  step_.clear();
  const NodeId here = graph_.add_keyframe(batch.robot, batch.time, batch.odometry);
  auto& sources = sources_[batch.robot];
  // Merged-away and retired segments leave the robot's local set; merged-away
  // ones leave the map too (the surviving id carries the geometry).
  for (const auto& m : batch.merges) {
    sources.erase(m.before);
    map_.erase(m.before);
    placed_.erase(m.before);
  }
  for (SegmentId id : batch.retired) sources.erase(id);
  const Eigen::Isometry3d odom_inv = batch.odometry.inverse();
  for (const auto& obs : batch.described) {
    Source& s = sources[obs.id];
    s.obs = obs;
    s.where = {here, (odom_inv * obs.centroid.cast<double>()).cast<float>(), batch.time, {}};
    const Eigen::Isometry3f to_local = odom_inv.cast<float>();
    for (const auto& q : obs.sample) s.where.local_sample.push_back(to_local * q);
    s.neighbours.clear();
    if (map_.size() >= static_cast<size_t>(params_.matching.min_map_segments) &&
        !(params_.matching.exclude_vehicles && obs.semantic == kSemanticVehicle))
      map_.knn(obs.descriptor, params_.matching.knn, &s.neighbours);
  }

  // Candidates, grouped by the component of the target segment's robot.
  std::map<int, std::vector<Match>> by_target;
  // Explicit return type: an Eigen expression returned by `auto` would dangle.
  const auto src_pose = [&](const Placed& p) -> Eigen::Vector3f {
    return (graph_.pose(p.link) * p.local.cast<double>()).cast<float>();
  };
  for (auto& [id, s] : sources) {
    if (s.neighbours.empty()) continue;
    const Eigen::Vector3f a = src_pose(s.where);
    for (const auto& n : s.neighbours) {
      if (n.id == id) continue;
      const MapSegment* t = map_.find(n.id);
      auto pt = placed_.find(n.id);
      if (!t || pt == placed_.end()) continue;
      if (t->robot == batch.robot && std::abs(t->time - batch.time) < params_.matching.min_time_between_segments_s)
        continue;
      by_target[t->robot].push_back({id, n.id, a, world_centroid(n.id)});
    }
  }
  bool localized = false;
  for (auto& [target_robot, matches] : by_target) {
    auto& rec = recognizers_[{batch.robot, target_robot}];
    if (!rec) rec = std::make_unique<Recognizer>(params_.recognition);
    const auto found = rec->recognize(matches);
    if (found.empty()) continue;
    auto last = last_localization_.find({batch.robot, target_robot});
    if (last != last_localization_.end() && batch.time - last->second < params_.min_time_between_localizations_s)
      continue;
    const Recognition& r = found.front();
    // The target keyframe: where the target robot was when it saw the matched segments (median time).
    std::vector<double> times;
    for (const auto& m : r.matches) times.push_back(placed_.at(m.target).time);
    std::nth_element(times.begin(), times.begin() + static_cast<long>(times.size() / 2), times.end());
    Localization loc;
    loc.time = batch.time;
    loc.source_robot = batch.robot;
    loc.target_robot = target_robot;
    loc.pairs = r.matches.size();
    loc.a = graph_.nearest(target_robot, times[times.size() / 2]);
    loc.b = here;
    loc.transform = r.transform;
    // Refine on the matched segments' points.
    std::vector<Eigen::Vector3f> src_pts, tgt_pts;
    for (const auto& m : r.matches) {
      const auto a = world_sample(sources.at(m.source).where), b = world_sample(placed_.at(m.target));
      src_pts.insert(src_pts.end(), a.begin(), a.end());
      tgt_pts.insert(tgt_pts.end(), b.begin(), b.end());
    }
    const IcpResult icp = refine_icp(src_pts, tgt_pts, r.transform, 0.3, 30);
    if (icp.inlier_fraction >= params_.icp_min_inlier_fraction) loc.transform = icp.transform;
    loc.a_T_b = graph_.pose(loc.a).inverse() * loc.transform * graph_.pose(loc.b);
    if (!graph_.add_closure({loc.a, loc.b, loc.a_T_b})) continue;
    graph_.optimise();
    last_localization_[{batch.robot, target_robot}] = batch.time;
    step_.push_back(loc);
    all_.push_back(loc);
    localized = true;
  }
  // Without a localization this scan, its descriptions join the target map
  // (a localizing scan's segments would duplicate what they matched).
  if (!localized) {
    for (const auto& obs : batch.described) {
      const Source& s = sources[obs.id];
      map_.upsert({obs.id, batch.robot, batch.time, obs.centroid, obs.descriptor, obs.semantic, obs.points});
      placed_[obs.id] = s.where;
    }
    for (SegmentId id : map_.filter_duplicates()) placed_.erase(id);
  }
  return step_;
}

}  // namespace segmap
