#include "core/pipeline/localizer.hpp"

#include <algorithm>
#include <optional>
#include <unordered_map>

#include "core/common/files.hpp"
#include "core/common/stage_timer.hpp"
#include "core/recognition/refine.hpp"

namespace segmap {

namespace {
constexpr size_t kMaxRefinementPoints = 1024;
// The local-map pass starts from the matched segments' refinement, close to
// its end: a few iterations settle it.
constexpr int kLocalMapIterations = 10;

// Keeps at most n of the points, spread evenly over them.
void keep_spread(std::vector<Eigen::Vector3f>* pts, size_t n) {
  if (pts->size() <= n) return;
  const double step = static_cast<double>(pts->size()) / static_cast<double>(n);
  for (size_t k = 0; k < n; ++k) (*pts)[k] = (*pts)[static_cast<size_t>(static_cast<double>(k) * step)];
  pts->resize(n);
}
}  // namespace

PoseError pose_error(const Eigen::Isometry3d& estimate, const Eigen::Isometry3d& truth) {
  const Eigen::Isometry3d err = estimate.inverse() * truth;
  return {err.translation().norm(), Eigen::AngleAxisd(err.linear()).angle() * 180.0 / M_PI};
}

bool LocalizerParams::IsValid(std::string* error) const {
  return matching.IsValid(error) && recognition.IsValid(error) && backend.IsValid(error);
}

Localizer::Localizer(const LocalizerParams& params, DescriptorIdentity descriptor)
    : params_(params), descriptor_(std::move(descriptor)), map_(params.matching), graph_(params.backend) {}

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

PoseGraph Localizer::optimisation_job() {
  optimise_pending_ = false;
  return graph_;
}

bool Localizer::adopt_optimisation(const PoseGraph& optimised) {
  if (graph_.adopt(optimised)) return true;
  optimise_pending_ = true;  // linked meanwhile: optimise the new graph
  return false;
}

void Localizer::set_live_params(const LocalizerParams& p) {
  params_.matching = p.matching;
  params_.min_time_between_localizations_s = p.min_time_between_localizations_s;
  params_.icp_min_inlier_fraction = p.icp_min_inlier_fraction;
}

// One batch (reference §9-10): update the robot's live segments and their kNN
// candidates, verify the candidates per target robot, close the loop in the
// pose graph, and extend the map with what did not localize.
const std::vector<Localization>& Localizer::process(const SegmentBatch& batch) {
  times_ = {};
  step_.clear();
  ++counts_.batches;
  counts_.views += batch.described.size();
  NodeId here;
  std::map<int, std::vector<Match>> candidates;
  {
    StageTimer timer(&times_.match_ms);
    here = graph_.add_keyframe(batch.robot, batch.time, batch.odometry);
    update_live_segments(batch, here);
    candidates = candidates_by_target(batch);
  }
  bool localized = false;
  for (auto& [target_robot, matches] : candidates) {
    std::optional<Localization> loc;
    {
      StageTimer timer(&times_.verify_ms);
      loc = verify(batch, here, target_robot, matches);
    }
    if (loc && close_loop(*loc)) localized = true;
  }
  // Without a localization this scan, its descriptions join the target map
  // (a localizing scan's segments would duplicate what they matched).
  if (!localized && !params_.localization_only) extend_map(batch);
  return step_;
}

void Localizer::update_live_segments(const SegmentBatch& batch, NodeId here) {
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
    s.where = Placed{};
    s.where.link = here;
    s.where.local = (odom_inv * obs.centroid.cast<double>()).cast<float>();
    s.where.time = batch.time;
    const Eigen::Isometry3f to_local = odom_inv.cast<float>();
    for (const auto& q : obs.sample) s.where.local_sample.push_back(to_local * q);
    s.where.has_alignment = true;
    s.where.alignment = obs.alignment;
    s.where.local_T_odometry = to_local;
    s.where.aligned_descriptor = obs.aligned_descriptor;
    s.neighbours.clear();
    if (map_.size() < static_cast<size_t>(params_.matching.min_map_segments)) ++counts_.views_before_map;
    else if (params_.matching.exclude_vehicles && obs.semantic == kSemanticVehicle) ++counts_.views_vehicles;
    else map_.knn(obs.descriptor, params_.matching.knn, &s.neighbours);
  }
}

std::map<int, std::vector<Match>> Localizer::candidates_by_target(const SegmentBatch& batch) const {
  std::map<int, std::vector<Match>> by_target;
  // Many live segments share neighbours: each map segment is looked up and
  // placed in the world once a call.
  struct Target {
    const MapSegment* segment = nullptr;  // null: gone from the map, or not placed
    Eigen::Vector3f world;
  };
  std::unordered_map<SegmentId, Target> targets;
  targets.reserve(map_.size());
  for (const auto& [id, s] : sources_.at(batch.robot)) {
    if (s.neighbours.empty()) continue;
    const Eigen::Vector3f a = (graph_.pose(s.where.link) * s.where.local.cast<double>()).cast<float>();
    for (const auto& n : s.neighbours) {
      if (n.id == id) continue;
      auto [it, fresh] = targets.try_emplace(n.id);
      if (fresh) {
        const MapSegment* t = map_.find(n.id);
        const auto placed = placed_.find(n.id);
        if (t && placed != placed_.end()) {
          it->second.segment = t;
          it->second.world = (graph_.pose(placed->second.link) * placed->second.local.cast<double>()).cast<float>();
        }
      }
      const MapSegment* t = it->second.segment;
      if (!t) continue;
      if (t->robot == batch.robot && std::abs(t->time - batch.time) < params_.matching.min_time_between_segments_s)
        continue;
      by_target[t->robot].push_back({id, n.id, a, it->second.world});
    }
  }
  return by_target;
}

std::optional<Localization> Localizer::verify(const SegmentBatch& batch, NodeId here, int target_robot,
                                              const std::vector<Match>& matches) {
  auto& rec = recognizers_[{batch.robot, target_robot}];
  if (!rec) rec = std::make_unique<Recognizer>(params_.recognition);
  ++counts_.verifications;
  counts_.candidates += matches.size();
  const auto found = rec->recognize(matches);
  if (found.empty()) return std::nullopt;
  ++counts_.recognitions;
  const auto last = last_localization_.find({batch.robot, target_robot});
  if (last != last_localization_.end() && batch.time - last->second < params_.min_time_between_localizations_s) {
    ++counts_.rate_limited;
    return std::nullopt;
  }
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
  // Refine on the matched segments' points: the source's spread evenly over
  // at most kMaxRefinementPoints (each costs a 27-cell lookup per iteration,
  // and a large cluster brings 256 per segment), the target's all (they only
  // fill the lookup's hash grid).
  const auto& sources = sources_.at(batch.robot);
  std::vector<Eigen::Vector3f> src_pts, tgt_pts;
  for (const auto& m : r.matches) {
    const auto a = world_sample(sources.at(m.source).where), b = world_sample(placed_.at(m.target));
    src_pts.insert(src_pts.end(), a.begin(), a.end());
    tgt_pts.insert(tgt_pts.end(), b.begin(), b.end());
  }
  keep_spread(&src_pts, kMaxRefinementPoints);
  const IcpResult icp = refine_icp(src_pts, tgt_pts, r.transform, 0.3, 30);
  if (icp.inlier_fraction >= params_.icp_min_inlier_fraction) {
    loc.transform = icp.transform;
    ++counts_.refined;
  } else {
    ++counts_.refinement_refused;
  }
  // Then on the two local maps: every live segment of the source robot, and
  // the map segments of the target's frame around where they land.
  refine_on_local_maps(batch, target_robot, &loc.transform);
  loc.a_T_b = graph_.pose(loc.a).inverse() * loc.transform * graph_.pose(loc.b);
  return loc;
}

void Localizer::refine_on_local_maps(const SegmentBatch& batch, int target_robot, Eigen::Isometry3d* transform) {
  std::vector<Eigen::Vector3f> src_pts, tgt_pts;
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(1e30), hi = -lo;
  for (const auto& [id, s] : sources_.at(batch.robot)) {
    for (const auto& p : world_sample(s.where)) {
      src_pts.push_back(p);
      const Eigen::Vector3d q = *transform * p.cast<double>();
      lo = lo.cwiseMin(q);
      hi = hi.cwiseMax(q);
    }
  }
  if (src_pts.empty()) return;
  const Eigen::Vector3f margin = Eigen::Vector3f::Constant(1.0f);
  const Eigen::Vector3f flo = lo.cast<float>() - margin, fhi = hi.cast<float>() + margin;
  for (const auto& [id, t] : map_.segments()) {
    if (!graph_.linked(t.robot, target_robot)) continue;
    if (t.robot == batch.robot && std::abs(t.time - batch.time) < params_.matching.min_time_between_segments_s) continue;
    const auto it = placed_.find(id);
    if (it == placed_.end()) continue;
    const Eigen::Vector3f c = world_centroid(id);
    if ((c.array() < flo.array()).any() || (c.array() > fhi.array()).any()) continue;
    const auto b = world_sample(it->second);
    tgt_pts.insert(tgt_pts.end(), b.begin(), b.end());
  }
  keep_spread(&src_pts, kMaxRefinementPoints);
  const IcpResult icp = refine_icp(src_pts, tgt_pts, *transform, 0.3, kLocalMapIterations);
  ++counts_.local_map_refinements;
  if (icp.inlier_fraction >= params_.icp_min_inlier_fraction) {
    *transform = icp.transform;
    ++counts_.local_map_refined;
  }
}

bool Localizer::close_loop(const Localization& loc) {
  if (!params_.localization_only) {
    if (!graph_.add_closure({loc.a, loc.b, loc.a_T_b})) return false;
    if (params_.defer_optimisation) {
      optimise_pending_ = true;
    } else {
      StageTimer timer(&times_.optimise_ms);
      graph_.optimise();
    }
  }
  last_localization_[{loc.source_robot, loc.target_robot}] = loc.time;
  ++counts_.localizations;
  const size_t extra = loc.pairs - std::min(loc.pairs, static_cast<size_t>(params_.recognition.min_cluster_size));
  ++counts_.by_pairs[std::min<size_t>(extra, counts_.by_pairs.size() - 1)];
  step_.push_back(loc);
  all_.push_back(loc);
  return true;
}

void Localizer::extend_map(const SegmentBatch& batch) {
  const auto& sources = sources_.at(batch.robot);
  for (const auto& obs : batch.described) {
    map_.upsert({obs.id, batch.robot, batch.time, obs.centroid, obs.descriptor, obs.semantic, obs.points});
    placed_[obs.id] = sources.at(obs.id).where;
  }
  for (SegmentId id : map_.filter_duplicates()) placed_.erase(id);
}

std::vector<Localizer::Decodable> Localizer::decodable() const {
  std::vector<Decodable> out;
  for (const auto& [id, s] : map_.segments()) {
    const Placed& p = placed_.at(id);
    if (!p.has_alignment) continue;
    out.push_back({id, s.robot, s.semantic, p.aligned_descriptor.empty() ? &s.descriptor : &p.aligned_descriptor, p.alignment,
                   graph_.pose(p.link).cast<float>() * p.local_T_odometry});
  }
  return out;
}

Status Localizer::save(const std::string& path, size_t* bytes) const {
  const std::string b = serialize();
  if (bytes) *bytes = b.size();
  return write_file_atomically(path, b);
}

Status Localizer::load(const std::string& path) {
  auto bytes = read_file(path);
  if (!bytes) return Error{bytes.error()};
  return deserialize(*bytes, path);
}

std::string Localizer::serialize(const std::vector<StreamPosition>& streams) const {
  return encode_map_file(descriptor_, graph_, map_, placed_, streams);
}

Status Localizer::deserialize(const std::string& bytes, const std::string& name) {
  MapState read(params_.backend, params_.matching);
  if (Status s = decode_map_file(bytes, name, &read); !s) return s;
  if (const std::string no = identity_refusal(name, read.made_by, descriptor_, "this process"); !no.empty())
    return Error{no + ": they would match each other silently worse, if at all"};
  // Everything parsed: only now replace the state.
  graph_ = std::move(read.graph);
  map_ = std::move(read.map);
  placed_ = std::move(read.placed);
  streams_ = std::move(read.streams);
  if (!descriptor_.known()) descriptor_ = read.made_by;
  sources_.clear();
  recognizers_.clear();
  return Status::Ok();
}

}  // namespace segmap
