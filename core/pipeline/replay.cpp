#include "core/pipeline/replay.hpp"

#include <algorithm>
#include <cmath>
#include <memory>
#include <optional>

#include "core/pipeline/robot.hpp"
#include "core/pipeline/schedule.hpp"

namespace segmap {

double absolute_trajectory_error(const std::vector<Eigen::Vector3d>& est, const std::vector<Eigen::Vector3d>& truth) {
  if (est.size() < 3 || est.size() != truth.size()) return 0.0;
  Eigen::Matrix3Xd a(3, est.size()), b(3, est.size());
  for (size_t i = 0; i < est.size(); ++i) {
    a.col(static_cast<Eigen::Index>(i)) = est[i];
    b.col(static_cast<Eigen::Index>(i)) = truth[i];
  }
  const Eigen::Matrix4d T = Eigen::umeyama(a, b, false);
  double s = 0;
  for (size_t i = 0; i < est.size(); ++i)
    s += ((T.topLeftCorner<3, 3>() * est[i] + T.topRightCorner<3, 1>()) - truth[i]).squaredNorm();
  return std::sqrt(s / static_cast<double>(est.size()));
}

std::vector<Revisit> count_revisits(const std::vector<std::vector<double>>& times,
                                   const std::vector<std::vector<Eigen::Vector3d>>& truth, int first_robot,
                                   double radius_m, double min_gap_same_robot_s, double window_s) {
  std::vector<Revisit> out;
  const double r2 = radius_m * radius_m;
  for (size_t s = 0; s < truth.size(); ++s) {
    for (size_t t = 0; t < truth.size(); ++t) {
      if (truth[s].size() != times[s].size() || truth[t].size() != times[t].size()) continue;
      Revisit v{first_robot + static_cast<int>(s), first_robot + static_cast<int>(t), 0, 0, 0};
      double last_window = -1;
      for (size_t i = 0; i < truth[s].size(); ++i) {
        const double ti = times[s][i];
        const double latest = s == t ? ti - min_gap_same_robot_s : ti;
        // A new window opens window_s after the last counted one (the rate limit's rule).
        if (last_window >= 0 && ti - last_window < window_s) continue;
        for (size_t j = 0; j < truth[t].size() && times[t][j] < latest; ++j)
          if ((truth[s][i] - truth[t][j]).squaredNorm() < r2) {
            ++v.windows;
            last_window = ti;
            break;
          }
      }
      if (v.windows > 0) out.push_back(v);
    }
  }
  return out;
}

Result<ReplayResult> replay(const std::vector<std::string>& dirs, const Config& config, const ReplayOptions& options,
                            const std::function<void(const ReplayLocalization&)>& on_localization) {
  struct Robot {
    io::Recording seq;
    std::vector<Eigen::Isometry3d> odometry;  // recorded, or filled scan by scan by ICP
    std::unique_ptr<RobotPipeline> pipeline;
    size_t next = 0;
    std::vector<NodeId> nodes;
  };
  if (!options.odometry.empty() && options.odometry.size() != dirs.size())
    return Error{"replay: " + std::to_string(options.odometry.size()) + " odometry sources for " +
                 std::to_string(dirs.size()) + " robots"};
  LocalizerParams lp = config.localization;
  lp.localization_only = !options.map_in.empty();
  auto model = load_descriptor(config.front_end.description);
  if (!model) return Error{model.error()};
  Localizer localizer(lp, model->identity);
  int first = 0;  // robot ids continue after a loaded map's robots
  if (!options.map_in.empty()) {
    auto s = localizer.load(options.map_in);
    if (!s) return Error{s.error()};
    for (int r : localizer.graph().robots()) first = std::max(first, r + 1);
  }
  std::vector<Robot> robots(dirs.size());
  for (size_t r = 0; r < dirs.size(); ++r) {
    auto seq = io::open_recording(dirs[r], options.topics);
    if (!seq) return Error{seq.error()};
    robots[r].seq = std::move(*seq);
    const auto source = options.odometry.empty() ? config.odometry.source : options.odometry[r];
    if (source == OdometryParams::Source::kFile) {
      robots[r].odometry = !robots[r].seq.odometry.empty() ? robots[r].seq.odometry : robots[r].seq.poses;
      if (robots[r].odometry.empty())
        return Error{dirs[r] + ": neither odometry.txt nor poses.txt (or set [odometry] source = \"icp\")"};
    }
    robots[r].pipeline = std::make_unique<RobotPipeline>(config, source, first + static_cast<int>(r), *model);
  }
  ReplayResult result;
  while (true) {
    const int pick = earliest_robot(robots.size(), [&](size_t r) -> std::optional<double> {
      const Robot& rb = robots[r];
      if (rb.next >= rb.seq.size()) return std::nullopt;
      return rb.seq.times[rb.next];
    });
    if (pick < 0) break;
    Robot& rb = robots[static_cast<size_t>(pick)];
    const size_t i = rb.next++;
    auto scan = io::read_scan(rb.seq, i);
    if (!scan) return Error{scan.error()};
    const Eigen::Isometry3d recorded = rb.pipeline->uses_icp() ? Eigen::Isometry3d::Identity() : rb.odometry[i];
    const SegmentBatch& batch = rb.pipeline->step(*scan, rb.seq.times[i], recorded);
    if (rb.pipeline->uses_icp()) rb.odometry.push_back(batch.odometry);
    const auto& found = localizer.process(batch);
    const RobotStepTimes& st = rb.pipeline->times();
    const LocalizerTimes& lt = localizer.last_times();
    result.costs.push_back({first + pick, batch.described.size(), rb.pipeline->front_end().history().waiting(),
                            st.odometry_ms, st.filter_ms, st.voxel_ms, st.segment_ms, st.preprocess_ms, st.describe_ms,
                            lt.match_ms, lt.verify_ms, lt.optimise_ms});
    for (const Localization& loc : found) {
      ReplayLocalization rl{loc};
      // Ground truth is known for the replayed robots (not for a loaded map's).
      const int ia = loc.a.robot - first, ib = loc.b.robot - first;
      if (ia >= 0 && ib >= 0 && !robots[static_cast<size_t>(ia)].seq.poses.empty() &&
          !robots[static_cast<size_t>(ib)].seq.poses.empty()) {
        const Robot& ra = robots[static_cast<size_t>(ia)];
        const Robot& rbb = robots[static_cast<size_t>(ib)];
        const Eigen::Isometry3d truth = ra.seq.poses[loc.a.index].inverse() * rbb.seq.poses[loc.b.index];
        const PoseError err = pose_error(loc.a_T_b, truth);
        rl.truth_known = true;
        rl.translation_error_m = err.translation_m;
        rl.rotation_error_deg = err.rotation_deg;
        rl.is_true = err.is_true();
      }
      if (on_localization) on_localization(rl);
      result.localizations.push_back(rl);
    }
    rb.nodes.push_back({first + pick, localizer.graph().keyframes(first + pick) - 1});  // every scan is a keyframe
  }
  for (size_t r = 0; r < robots.size(); ++r) {
    Robot& rb = robots[r];
    ReplayRobot out;
    out.dir = dirs[r];
    out.notes = rb.seq.notes;
    out.scans = rb.nodes.size();
    out.odometry_skipped = rb.pipeline->odometry_skipped();
    for (const auto& [id, seg] : rb.pipeline->front_end().history().segments()) out.segments += seg.merged_into == kNoId;
    std::vector<Eigen::Vector3d> odo, est, gt;
    for (size_t i = 0; i < rb.nodes.size(); ++i) {
      const Eigen::Isometry3d p = localizer.graph().pose(rb.nodes[i]);
      out.optimised.push_back({rb.seq.times[i], p});
      odo.push_back(rb.odometry[i].translation());
      est.push_back(p.translation());
      if (!rb.seq.poses.empty()) gt.push_back(rb.seq.poses[i].translation());
    }
    out.odometry_positions = odo;
    out.truth_positions = gt;
    if (!gt.empty()) {
      out.has_truth = true;
      out.ate_odometry_m = absolute_trajectory_error(odo, gt);
      out.ate_optimised_m = absolute_trajectory_error(est, gt);
    }
    result.robots.push_back(std::move(out));
  }
  result.map_segments = localizer.map().size();
  result.first_robot = first;
  result.counts = localizer.counts();
  std::vector<std::vector<double>> times;
  std::vector<std::vector<Eigen::Vector3d>> truth;
  for (const ReplayRobot& r : result.robots) {
    times.emplace_back();
    for (const StampedPose& p : r.optimised) times.back().push_back(p.time);
    truth.push_back(r.truth_positions);
  }
  result.revisits = count_revisits(times, truth, first, options.revisit_radius_m,
                                   config.localization.matching.min_time_between_segments_s,
                                   config.localization.min_time_between_localizations_s);
  // Each localization tallied on its pair; a pair the truth saw no revisit of
  // is listed too (0 windows).
  for (const ReplayLocalization& rl : result.localizations) {
    const auto& l = rl.localization;
    auto v = std::find_if(result.revisits.begin(), result.revisits.end(), [&](const Revisit& r) {
      return r.source_robot == l.source_robot && r.target_robot == l.target_robot;
    });
    if (v == result.revisits.end()) {
      if (!rl.truth_known) continue;
      v = result.revisits.insert(result.revisits.end(), Revisit{l.source_robot, l.target_robot, 0, 0, 0});
    }
    ++v->localizations;
    v->true_localizations += rl.is_true;
  }
  if (!options.map_out.empty()) {
    auto s = localizer.save(options.map_out, &result.map_bytes);
    if (!s) return Error{s.error()};
  }
  return result;
}

}  // namespace segmap
