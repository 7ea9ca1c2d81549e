#include "core/io/recording.hpp"

#include <algorithm>
#include <optional>
#include <set>

#include "core/io/kitti.hpp"
#include "core/io/ros2_messages.hpp"
#include "core/io/scan_source.hpp"

namespace segmap::io {
namespace {

struct PoseSample {
  double time = 0.0;
  Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
};

std::string under(const std::string& ns, const std::string& topic) {
  if (topic.empty() || topic.front() == '/' || ns.empty()) return topic;
  return (ns.back() == '/' ? ns : ns + "/") + topic;
}

bool in_namespace(const std::string& topic, const std::string& ns) {
  if (ns.empty()) return true;
  const std::string prefix = ns.back() == '/' ? ns : ns + "/";
  return topic.rfind(prefix, 0) == 0;
}

// The channel ids of one topic (a writer may repeat a channel record).
struct Topic {
  std::string name;
  std::string schema;
  std::set<uint16_t> channels;
};

std::vector<Topic> topics_of(const mcap::File& f) {
  std::vector<Topic> out;
  for (const auto& [id, channel] : f.channels) {
    const std::string& topic = channel.topic;
    auto it = std::find_if(out.begin(), out.end(), [&](const Topic& t) { return t.name == topic; });
    if (it == out.end()) {
      out.push_back({topic, f.schema_of(id), {}});
      it = out.end() - 1;
    }
    it->channels.insert(id);
  }
  return out;
}

std::string list(const std::vector<Topic>& topics) {
  std::string s;
  for (const auto& t : topics) s += (s.empty() ? "" : ", ") + t.name + " (" + (t.schema.empty() ? "no schema" : t.schema) + ")";
  return s.empty() ? "no topics" : s;
}

// The named topic (which must carry one of `schemas`), or the only topic of
// schemas[0] under the namespace.
Result<Topic> pick(const mcap::File& f, const std::vector<Topic>& all, const std::string& named, const std::string& ns,
                   const std::vector<std::string>& schemas, const char* option, const std::string& besides = "") {
  if (!named.empty()) {
    const std::string name = under(ns, named);
    for (const auto& t : all) {
      if (t.name != name) continue;
      if (std::find(schemas.begin(), schemas.end(), t.schema) == schemas.end())
        return Error{f.path + ": topic " + name + " carries " + (t.schema.empty() ? "no schema" : t.schema) +
                     ", not " + schemas[0] + (schemas.size() > 1 ? " or " + schemas[1] : std::string())};
      for (uint16_t id : t.channels)
        if (f.channels.at(id).message_encoding != "cdr")
          return Error{f.path + ": topic " + name + " is encoded as '" + f.channels.at(id).message_encoding +
                       "' (this build reads ROS 2's cdr)"};
      return t;
    }
    return Error{f.path + ": no topic " + name + " (it holds " + list(all) + ")"};
  }
  std::vector<Topic> found;
  for (const auto& t : all)
    if (t.schema == schemas[0] && in_namespace(t.name, ns) && t.name != besides) found.push_back(t);
  if (found.size() == 1) return pick(f, all, found[0].name, "", schemas, option);
  return Error{f.path + ": " + (found.empty() ? "no " : std::to_string(found.size()) + " ") + schemas[0] + " topics" +
               (ns.empty() ? "" : " under " + ns) + (found.empty() ? "" : ": name one with " + std::string(option)) +
               " (it holds " + list(all) + ")"};
}

std::vector<mcap::MessageRef> messages_of(const mcap::File& f, const Topic& t) {
  std::vector<mcap::MessageRef> out;
  for (const auto& m : f.messages)
    if (t.channels.count(m.channel)) out.push_back(m);
  return out;
}

std::string message_at(const mcap::File& f, const mcap::MessageRef& m) {
  return f.path + ": offset " + std::to_string(m.record_offset) + ": ";
}

// Pose samples of an Odometry topic, or of the transforms to `frame` in a TF
// topic; `*child` (when given) gets the first Odometry's child frame.
Result<std::vector<PoseSample>> pose_samples(const mcap::File& f, const Topic& t, const std::string& frame,
                                             std::string* child = nullptr) {
  std::vector<PoseSample> out;
  for (const auto& m : messages_of(f, t)) {
    auto bytes = mcap::read_message(f, m);
    if (!bytes) return Error{bytes.error()};
    if (t.schema == ros2::kOdometry) {
      auto o = ros2::decode_odometry(*bytes);
      if (!o) return Error{message_at(f, m) + t.name + ": " + o.error()};
      if (child && out.empty()) *child = o->child_frame_id;
      out.push_back({o->header.stamp, o->parent_T_child});
    } else {
      auto tf = ros2::decode_tf_message(*bytes);
      if (!tf) return Error{message_at(f, m) + t.name + ": " + tf.error()};
      for (const auto& x : *tf)
        if (x.child_frame_id == frame) out.push_back({x.header.stamp, x.parent_T_child});
    }
  }
  std::stable_sort(out.begin(), out.end(), [](const PoseSample& a, const PoseSample& b) { return a.time < b.time; });
  return out;
}

// The pose at `time` between the two samples around it (translation linear,
// rotation slerp), or false outside the samples or across a gap.
bool pose_at(const std::vector<PoseSample>& s, double time, double max_gap_s, Eigen::Isometry3d* out) {
  auto it = std::lower_bound(s.begin(), s.end(), time, [](const PoseSample& p, double t) { return p.time < t; });
  if (it == s.end()) return false;
  if (it->time == time) { *out = it->pose; return true; }
  if (it == s.begin()) return false;
  const PoseSample& b = *it;
  const PoseSample& a = *(it - 1);
  if (b.time - a.time > max_gap_s) return false;
  const double u = (time - a.time) / (b.time - a.time);
  const Eigen::Quaterniond qa(a.pose.linear()), qb(b.pose.linear());
  out->setIdentity();
  out->linear() = qa.slerp(u, qb).toRotationMatrix();
  out->translation() = (1.0 - u) * a.pose.translation() + u * b.pose.translation();
  return true;
}

// parent_T_child of the newest /tf_static transform to `child`, if any.
std::optional<ros2::StampedTransform> static_transform_to(const mcap::File& f, const std::vector<Topic>& all,
                                                        const std::string& ns, const std::string& child) {
  std::optional<ros2::StampedTransform> found;
  for (const auto& t : all) {
    if (t.schema != ros2::kTFMessage || (t.name != "/tf_static" && t.name != under(ns, "tf_static"))) continue;
    for (const auto& m : messages_of(f, t)) {
      auto bytes = mcap::read_message(f, m);
      if (!bytes) continue;
      auto tf = ros2::decode_tf_message(*bytes);
      if (!tf) continue;
      for (const auto& x : *tf)
        if (x.child_frame_id == child) found = x;
    }
  }
  return found;
}

Result<Recording> open_kitti(const std::string& dir) {
  auto seq = open_kitti_sequence(dir);
  if (!seq) return Error{seq.error()};
  Recording r;
  r.source = dir;
  const size_t n = seq->scan_files.size();
  r.scan_files = std::move(seq->scan_files);
  for (size_t i = 0; i < n; ++i) r.times.push_back(seq->times.empty() ? 0.1 * static_cast<double>(i) : seq->times[i]);
  if (!seq->poses.empty()) r.poses.assign(seq->poses.begin(), seq->poses.begin() + static_cast<long>(n));
  if (!seq->odometry.empty()) r.odometry.assign(seq->odometry.begin(), seq->odometry.begin() + static_cast<long>(n));
  return r;
}

Result<Recording> open_mcap(const std::string& path, const RecordingTopics& want) {
  auto file = mcap::open(path);
  if (!file) return Error{file.error()};
  Recording r;
  r.source = path + (want.ns.empty() ? "" : "#" + want.ns);
  r.mcap = std::move(*file);
  const mcap::File& f = r.mcap;
  const auto all = topics_of(f);
  auto points = pick(f, all, want.points, want.ns, {ros2::kPointCloud2}, "--points-topic");
  if (!points) return Error{points.error()};
  Result<Topic> odometry = Error{""};
  if (want.odometry.empty()) {
    odometry = pick(f, all, "", want.ns, {ros2::kOdometry}, "--odometry-topic", under(want.ns, want.truth));
    if (!odometry) {
      auto tf = pick(f, all, "/tf", "", {ros2::kTFMessage}, "--odometry-topic");
      if (!tf) return Error{odometry.error() + "; and no /tf"};
      odometry = std::move(tf);
    }
  } else {
    odometry = pick(f, all, want.odometry, want.ns, {ros2::kOdometry, ros2::kTFMessage}, "--odometry-topic");
    if (!odometry) return Error{odometry.error()};
  }

  // The clouds' stamps and frame, from their headers (the points are read when a scan is due).
  const std::vector<mcap::MessageRef> clouds = messages_of(f, *points);
  if (clouds.empty()) return Error{path + ": topic " + points->name + " holds no messages"};
  std::vector<double> stamps;
  std::string cloud_frame;
  for (const auto& m : clouds) {
    auto bytes = mcap::read_message(f, m);
    if (!bytes) return Error{bytes.error()};
    auto header = ros2::decode_header(*bytes);
    if (!header) return Error{message_at(f, m) + points->name + ": " + header.error()};
    if (cloud_frame.empty()) cloud_frame = header->frame_id;
    stamps.push_back(header->stamp);
  }

  // The robot's frame, its poses, and where the LiDAR sits in it.
  const auto cloud_mount = static_transform_to(f, all, want.ns, cloud_frame);
  std::string robot_frame;
  Result<std::vector<PoseSample>> odo = Error{""};
  if (odometry->schema == ros2::kTFMessage) {
    robot_frame = want.frame.empty() ? cloud_frame : want.frame;
    odo = pose_samples(f, *odometry, robot_frame);
    if (odo && odo->empty() && want.frame.empty() && cloud_mount) {
      robot_frame = cloud_mount->header.frame_id;
      odo = pose_samples(f, *odometry, robot_frame);
    }
  } else {
    odo = pose_samples(f, *odometry, "", &robot_frame);
  }
  if (!odo) return Error{odo.error()};
  if (odo->empty())
    return Error{path + ": " + odometry->name + " holds no pose of " + (robot_frame.empty() ? "the robot" : robot_frame)};
  Eigen::Isometry3d mount = Eigen::Isometry3d::Identity();
  if (robot_frame != cloud_frame) {
    if (cloud_mount && cloud_mount->header.frame_id == robot_frame) {
      mount = cloud_mount->parent_T_child;
    } else {
      r.notes.push_back("no /tf_static transform " + robot_frame + " -> " + cloud_frame +
                        ": the LiDAR is taken to sit at the odometry's frame");
    }
  }
  std::vector<PoseSample> truth;
  if (!want.truth.empty()) {
    auto t = pick(f, all, want.truth, want.ns, {ros2::kOdometry}, "--truth-topic");
    if (!t) return Error{t.error()};
    auto s = pose_samples(f, *t, "");
    if (!s) return Error{s.error()};
    truth = std::move(*s);
  }

  size_t out_of_order = 0, without_pose = 0, without_truth = 0;
  for (size_t i = 0; i < clouds.size(); ++i) {
    if (!r.times.empty() && stamps[i] <= r.times.back()) { ++out_of_order; continue; }
    Eigen::Isometry3d pose;
    if (!pose_at(*odo, stamps[i], want.max_pose_gap_s, &pose)) { ++without_pose; continue; }
    Eigen::Isometry3d true_pose = Eigen::Isometry3d::Identity();
    if (!truth.empty() && !pose_at(truth, stamps[i], want.max_pose_gap_s, &true_pose)) ++without_truth;
    r.times.push_back(stamps[i]);
    r.odometry.push_back(pose * mount);
    r.poses.push_back(true_pose * mount);
    r.clouds.push_back(clouds[i]);
  }
  if (truth.empty() || without_truth > 0) r.poses.clear();
  if (without_truth > 0) r.notes.push_back(std::to_string(without_truth) + " scans without a true pose: no ground truth used");
  if (out_of_order > 0) r.notes.push_back(std::to_string(out_of_order) + " scans skipped: stamp not after the previous scan's");
  if (without_pose > 0)
    r.notes.push_back(std::to_string(without_pose) + " scans skipped: no pose on " + odometry->name + " around their stamp");
  if (r.times.empty()) return Error{path + ": no scan of " + points->name + " has a pose on " + odometry->name};
  return r;
}

}  // namespace

bool is_recording_file(const std::string& input) {
  const std::string path = input.substr(0, input.find('#'));
  return path.size() > 5 && path.compare(path.size() - 5, 5, ".mcap") == 0;
}

Result<Recording> open_recording(const std::string& input, RecordingTopics topics) {
  if (!is_recording_file(input)) return open_kitti(input);
  const size_t hash = input.find('#');
  if (hash != std::string::npos && topics.ns.empty()) topics.ns = input.substr(hash + 1);
  return open_mcap(input.substr(0, hash), topics);
}

Result<PointCloud> read_scan(const Recording& r, size_t i) {
  if (!r.scan_files.empty()) return load_scan(r.scan_files.at(i));
  const mcap::MessageRef& m = r.clouds.at(i);
  auto bytes = mcap::read_message(r.mcap, m);
  if (!bytes) return Error{bytes.error()};
  auto scan = ros2::decode_point_cloud2(*bytes);
  if (!scan) return Error{message_at(r.mcap, m) + scan.error()};
  return std::move(scan->cloud);
}

}  // namespace segmap::io
