#include "tools/eval/real.hpp"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <sstream>

#include "core/common/files.hpp"
#include "core/io/kitti.hpp"
#include "core/io/scan_source.hpp"
#include "core/pipeline/batch.hpp"
#include "tools/dataset/label_votes.hpp"
#include "tools/dataset/point_index.hpp"

namespace segmap::eval {
namespace fs = std::filesystem;
namespace {

bool is_dir(const fs::path& p) {
  std::error_code ec;
  return fs::is_directory(p, ec);
}

Result<PointCloud> read_labelled_scan(const std::string& scan_file, const std::string& label_file) {
  auto scan = io::load_scan(scan_file);
  if (!scan) return Error{scan.error()};
  if (!label_file.empty()) {
    auto labels = io::read_semantic_kitti_labels(label_file, scan->size());
    if (!labels) return Error{labels.error()};
    scan->label = std::move(*labels);
  }
  return scan;
}

// One group per scan, each at the identity: scans without poses are not accumulated.
Status add_single_scans(const std::vector<std::string>& scans, const std::vector<std::string>& labels, RealSet* set) {
  for (size_t k = 0; k < scans.size(); ++k) {
    auto cloud = read_labelled_scan(scans[k], labels.empty() ? std::string() : labels[k]);
    if (!cloud) return Error{cloud.error()};
    set->groups.push_back({scans[k], {std::move(*cloud)}, {Eigen::Isometry3d::Identity()}});
  }
  return Status::Ok();
}

// A KITTI-layout folder: one group on its poses, else one group per scan.
Status add_kitti_folder(const std::string& dir, bool need_poses, RealSet* set) {
  auto seq = io::open_kitti_sequence(dir, /*partial_labels=*/true);
  if (!seq) return Error{seq.error()};
  if (seq->poses.empty()) {
    if (need_poses) return Error{dir + ": a revisit's pass needs poses.txt (both passes in one frame)"};
    return add_single_scans(seq->scan_files, seq->label_files, set);
  }
  ScanGroup g{dir, {}, {}};
  for (size_t k = 0; k < seq->scan_files.size(); ++k) {
    auto cloud = read_labelled_scan(seq->scan_files[k], seq->label_files.empty() ? std::string() : seq->label_files[k]);
    if (!cloud) return Error{cloud.error()};
    g.scans.push_back(std::move(*cloud));
    g.poses.push_back(seq->poses[k]);
  }
  set->groups.push_back(std::move(g));
  return Status::Ok();
}

bool any_labels(const RealSet& set) {
  for (const auto& g : set.groups)
    for (const auto& s : g.scans)
      if (s.has_labels()) return true;
  return false;
}

std::vector<std::string> files_with_extension(const fs::path& dir, const std::string& ext) {
  std::vector<std::string> out;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(dir, ec))
    if (e.is_regular_file() && e.path().extension() == ext) out.push_back(e.path().string());
  std::sort(out.begin(), out.end());
  return out;
}

struct Box {
  uint16_t kitti_class = 0;
  double h = 0, w = 0, l = 0, x = 0, y = 0, z = 0, ry = 0;
};

// KITTI object type -> SemanticKITTI class; 0 for types without one (DontCare).
uint16_t kitti_class_of_type(const std::string& type) {
  if (type == "Car") return 10;
  if (type == "Van" || type == "Misc") return 20;
  if (type == "Truck") return 18;
  if (type == "Tram") return 16;
  if (type == "Pedestrian" || type == "Person_sitting") return 30;
  if (type == "Cyclist") return 31;
  return 0;
}

}  // namespace

std::string kitti_class_name(uint16_t c) {
  static const std::map<uint16_t, const char*> names = {
      {0, "unlabeled"}, {1, "outlier"}, {10, "car"}, {11, "bicycle"}, {13, "bus"}, {15, "motorcycle"},
      {16, "on-rails"}, {18, "truck"}, {20, "other-vehicle"}, {30, "person"}, {31, "bicyclist"},
      {32, "motorcyclist"}, {40, "road"}, {44, "parking"}, {48, "sidewalk"}, {49, "other-ground"},
      {50, "building"}, {51, "fence"}, {52, "other-structure"}, {60, "lane-marking"}, {70, "vegetation"},
      {71, "trunk"}, {72, "terrain"}, {80, "pole"}, {81, "traffic-sign"}, {99, "other-object"},
      {252, "moving-car"}, {253, "moving-bicyclist"}, {254, "moving-person"}, {255, "moving-motorcyclist"},
      {256, "moving-on-rails"}, {257, "moving-bus"}, {258, "moving-truck"}, {259, "moving-other-vehicle"}};
  const auto it = names.find(c);
  return it == names.end() ? "class " + std::to_string(c) : it->second;
}

const char* real_kind_name(RealKind kind) {
  switch (kind) {
    case RealKind::kRevisit: return "revisit";
    case RealKind::kBoxes: return "boxes";
    case RealKind::kLabelled: return "labelled";
    case RealKind::kUnlabelled: return "unlabelled";
  }
  return "?";
}

Result<std::vector<uint32_t>> labels_from_boxes(const PointCloud& scan, const std::string& label_file,
                                                const std::string& calib_file, double margin_m) {
  auto calib = io::read_kitti_calib(calib_file);
  if (!calib) return Error{calib.error()};
  auto velo_to_cam = io::calib_transform(*calib, "Tr_velo_to_cam", calib_file);
  if (!velo_to_cam) return Error{velo_to_cam.error()};
  const auto r0 = calib->find("R0_rect");
  if (r0 == calib->end() || r0->second.size() != 9) return Error{calib_file + ": no 'R0_rect' entry of 9 values"};
  Eigen::Matrix3d R0;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) R0(r, c) = r0->second[r * 3 + c];
  auto text = read_file(label_file);
  if (!text) return Error{text.error()};
  std::vector<Box> boxes;
  std::vector<uint16_t> instance;
  std::istringstream in(*text);
  std::string line;
  for (int number = 1; std::getline(in, line); ++number) {
    std::istringstream fields(line);
    std::string type;
    double v[14];
    if (!(fields >> type)) continue;  // blank line
    for (double& x : v)
      if (!(fields >> x))
        return Error{label_file + ":" + std::to_string(number) + ": expected a type and 14 numbers (KITTI object label)"};
    const uint16_t c = kitti_class_of_type(type);
    if (c == 0) continue;
    // v: truncated occluded alpha x1 y1 x2 y2 h w l x y z rotation_y
    boxes.push_back({c, v[7], v[8], v[9], v[10], v[11], v[12], v[13]});
    instance.push_back(static_cast<uint16_t>(number));
  }
  const Eigen::Matrix3d R = R0 * velo_to_cam->linear();
  const Eigen::Vector3d t = R0 * velo_to_cam->translation();
  std::vector<uint32_t> labels(scan.size(), 0);
  for (size_t i = 0; i < scan.size(); ++i) {
    const Eigen::Vector3d q = R * scan.point(i).cast<double>() + t;
    for (size_t b = 0; b < boxes.size(); ++b) {
      const Box& x = boxes[b];
      const double dx = q.x() - x.x, dz = q.z() - x.z, dy = q.y() - x.y;
      const double u = std::cos(x.ry) * dx - std::sin(x.ry) * dz;
      const double w = std::sin(x.ry) * dx + std::cos(x.ry) * dz;
      if (std::abs(u) <= x.l / 2 + margin_m && std::abs(w) <= x.w / 2 + margin_m && dy >= -x.h - margin_m &&
          dy <= margin_m) {
        labels[i] = x.kitti_class | (uint32_t(instance[b]) << 16);
        break;
      }
    }
  }
  return labels;
}

Result<RealSet> read_real_set(const std::string& dir) {
  RealSet set;
  set.dir = dir;
  const fs::path root(dir);
  if (!is_dir(root)) return Error{dir + ": not a folder"};
  if (is_dir(root / "a") && is_dir(root / "b")) {
    set.kind = RealKind::kRevisit;
    for (const char* pass : {"a", "b"})
      if (Status s = add_kitti_folder((root / pass).string(), true, &set); !s) return Error{s.error()};
    if (!any_labels(set)) return Error{dir + ": a revisit needs labels/ in a/ and b/ (the ground truth)"};
    return set;
  }
  const fs::path objects = is_dir(root / "training" / "label_2") ? root / "training" : root;
  if (is_dir(objects / "label_2")) {
    set.kind = RealKind::kBoxes;
    const auto scans = files_with_extension(objects / "velodyne", ".bin");
    if (scans.empty()) return Error{(objects / "velodyne").string() + ": no .bin scans"};
    for (const auto& f : scans) {
      const std::string stem = fs::path(f).stem().string();
      auto cloud = io::load_scan(f);
      if (!cloud) return Error{cloud.error()};
      auto labels = labels_from_boxes(*cloud, (objects / "label_2" / (stem + ".txt")).string(),
                                      (objects / "calib" / (stem + ".txt")).string());
      if (!labels) return Error{labels.error()};
      cloud->label = std::move(*labels);
      set.groups.push_back({f, {std::move(*cloud)}, {Eigen::Isometry3d::Identity()}});
    }
    return set;
  }
  if (is_dir(root / "velodyne")) {
    if (Status s = add_kitti_folder(dir, false, &set); !s) return Error{s.error()};
  } else {
    std::vector<std::string> scans = files_with_extension(root, ".bin"), labels;
    for (const auto& f : files_with_extension(root, ".pcd")) scans.push_back(f);
    if (scans.empty()) return Error{dir + ": holds no a/ and b/, label_2/, velodyne/, .bin or .pcd scans"};
    for (const auto& f : scans) {
      const fs::path l = fs::path(f).replace_extension(".label");
      labels.push_back(fs::exists(l) ? l.string() : std::string());
    }
    if (Status s = add_single_scans(scans, labels, &set); !s) return Error{s.error()};
  }
  set.kind = any_labels(set) ? RealKind::kLabelled : RealKind::kUnlabelled;
  return set;
}

void segment_group(const ScanGroup& group, const FrontEndParams& params, RealSegments* out) {
  const uint16_t run = static_cast<uint16_t>(out->data.sources.size());
  out->data.sources.push_back(group.name);
  FrontEnd fe(params, 0);
  dataset::LabelVotes votes;
  for (size_t k = 0; k < group.scans.size(); ++k) {
    fe.process(group.scans[k], StampedPose{0.1 * double(k), group.poses[k]});
    const PointCloud& pts = fe.filtered();
    if (!pts.has_labels()) continue;
    for (size_t i = 0; i < pts.size(); ++i)
      votes.add(DynamicVoxelGrid::key_of(fe.local_map().cell_of(pts.point(i))), pts.label[i]);
  }
  for (const auto& [id, seg] : fe.history().segments()) {
    if (seg.merged_into != kNoId || seg.views.empty()) continue;
    const SegmentView& v = seg.views.back();
    if (v.points.empty()) continue;
    std::map<uint32_t, size_t> by_label;
    std::map<uint16_t, size_t> by_class;
    for (const auto& p : v.points) {
      const uint32_t l = votes.label(DynamicVoxelGrid::key_of(fe.local_map().cell_of(p)));
      ++by_label[l];
      ++by_class[io::semantic_class(l)];
    }
    const auto most = [](const auto& counts) {
      return std::max_element(counts.begin(), counts.end(), [](const auto& a, const auto& b) { return a.second < b.second; });
    };
    const auto label = most(by_label);
    const auto cls = most(by_class);
    dataset::Observation o;
    o.sequence = static_cast<uint32_t>(out->data.observations.size());
    o.run = run;
    o.time = v.time;
    o.centroid = v.centroid;
    o.points = v.points;
    const bool known = cls->first > 1;  // 0 unlabeled, 1 outlier
    o.semantic = known ? dataset::semantic_of_kitti_class(cls->first) : uint8_t{dataset::kOtherClass};
    o.object = io::instance_id(label->first) != 0 ? label->first : 0;
    out->data.observations.push_back(std::move(o));
    out->label.push_back(label->first);
    out->kitti_class.push_back(cls->first);
    out->purity.push_back(float(double(cls->second) / double(v.points.size())));
    out->truth.push_back(known ? dataset::semantic_of_kitti_class(cls->first) : kUnknownSemantic);
  }
}

bool RevisitParams::IsValid(std::string* error) const {
  if (!(overlap_radius_m > 0)) { *error = "overlap_radius_m must be > 0"; return false; }
  if (!(min_overlap > 0 && min_overlap <= 1)) { *error = "min_overlap must be in (0, 1]"; return false; }
  return true;
}

RevisitTruth revisit_truth(const RealSegments& s, uint16_t run_a, uint16_t run_b,
                           const std::vector<uint16_t>& distractor_runs, const RevisitParams& p) {
  RevisitTruth t;
  const auto& obs = s.data.observations;
  std::vector<size_t> earlier;
  for (size_t i = 0; i < obs.size(); ++i) {
    if (obs[i].run == run_b) t.later.push_back(i);
    if (obs[i].run == run_a) earlier.push_back(i);
  }
  t.database = earlier;
  for (size_t i = 0; i < obs.size(); ++i)
    if (std::find(distractor_runs.begin(), distractor_runs.end(), obs[i].run) != distractor_runs.end())
      t.database.push_back(i);
  const float r = static_cast<float>(p.overlap_radius_m);
  std::map<size_t, dataset::PointIndex> index;
  for (size_t i : earlier) index.emplace(i, dataset::PointIndex(obs[i].points, r));
  for (size_t i : t.later) {
    const dataset::PointIndex bi(obs[i].points, r);
    std::vector<size_t> pos, out;
    for (size_t j : earlier) {
      const bool thing = io::instance_id(s.label[i]) != 0;
      if (thing && s.label[i] == s.label[j]) { pos.push_back(j); continue; }
      const double ij = index.at(j).fraction_within(obs[i].points, r), ji = bi.fraction_within(obs[j].points, r);
      const bool stuff_alike = !thing && io::instance_id(s.label[j]) == 0 && s.truth[i] != kUnknownSemantic &&
                               s.kitti_class[i] == s.kitti_class[j];
      if (stuff_alike && ij >= p.min_overlap && ji >= p.min_overlap) pos.push_back(j);
      else if (ij > 0 || ji > 0) out.push_back(j);
    }
    t.positives.push_back(std::move(pos));
    t.left_out.push_back(std::move(out));
  }
  return t;
}

RevisitRetrieval revisit_retrieval(const RevisitTruth& t, const Descriptors& desc) {
  RevisitRetrieval r;
  r.database = t.database.size();
  std::vector<float> all_pos, all_neg;
  for (size_t q = 0; q < t.later.size(); ++q) {
    const size_t i = t.later[q];
    const auto& pos = t.positives[q];
    const auto& out = t.left_out[q];
    float nearest = INFINITY;
    std::vector<float> neg;
    for (size_t k : t.database) {
      const float d = l2(desc.row(i), desc.row(k), desc.dim);
      if (std::find(pos.begin(), pos.end(), k) != pos.end()) {
        all_pos.push_back(d);
        nearest = std::min(nearest, d);
      } else if (std::find(out.begin(), out.end(), k) == out.end()) {
        neg.push_back(d);
      }
    }
    all_neg.insert(all_neg.end(), neg.begin(), neg.end());
    if (pos.empty()) continue;
    r.ranks.push_back(1 + static_cast<size_t>(std::count_if(neg.begin(), neg.end(), [&](float d) { return d < nearest; })));
  }
  r.queries = r.ranks.size();
  r.positives = all_pos.size();
  r.negatives = all_neg.size();
  r.auc = auc_of(all_pos, all_neg);
  roc_curve(all_pos, all_neg, 200, &r.fpr, &r.tpr);
  if (r.ranks.empty()) return r;
  std::vector<size_t> sorted = r.ranks;
  std::sort(sorted.begin(), sorted.end());
  for (size_t k : sorted) {
    r.top1 += k == 1;
    r.top5 += k <= 5;
    r.mean_reciprocal_rank += 1.0 / double(k);
  }
  const double n = double(sorted.size());
  r.top1 /= n;
  r.top5 /= n;
  r.mean_reciprocal_rank /= n;
  r.median_rank = double(sorted[sorted.size() / 2]);
  r.max_rank = sorted.back();
  return r;
}

size_t SemanticsReport::scored() const {
  size_t n = 0;
  for (const auto& row : confusion)
    for (size_t c : row) n += c;
  return n;
}

double SemanticsReport::accuracy() const {
  const size_t n = scored();
  return n ? double(confusion[0][0] + confusion[1][1] + confusion[2][2]) / double(n) : 0.0;
}

double SemanticsReport::recall(int truth) const {
  const auto& row = confusion[truth];
  const size_t n = row[0] + row[1] + row[2];
  return n ? double(row[truth]) / double(n) : 0.0;
}

double SemanticsReport::called_vehicle(int truth) const {
  const auto& row = confusion[truth];
  const size_t n = row[0] + row[1] + row[2];
  return n ? double(row[dataset::kVehicle]) / double(n) : 0.0;
}

void add_semantics(const RealSegments& s, const std::vector<uint8_t>& predicted, const std::vector<uint16_t>& runs,
                   SemanticsReport* report) {
  for (size_t i = 0; i < s.truth.size(); ++i) {
    if (std::find(runs.begin(), runs.end(), s.data.observations[i].run) == runs.end()) continue;
    const uint8_t got = predicted[i];
    if (s.truth[i] == kUnknownSemantic) {
      ++report->unknown;
      ++report->unknown_predicted[got];
      continue;
    }
    ++report->confusion[s.truth[i]][got];
    ++report->by_class[s.kitti_class[i]][got];
  }
}

std::vector<RealLocalization> localize_groups(const std::vector<const ScanGroup*>& groups,
                                              const FrontEndParams& front_end, const LocalizerParams& localizer,
                                              const kernels::Network& net) {
  FrontEndParams fp = front_end;
  fp.description.descriptor = DescriptionParams::Descriptor::kCnn;
  Describer describer;
  describer.network = &net;
  std::string why;
  if (!kernels::select_isa(&describer.isa, &why)) describer.isa = kernels::Isa::kScalar;
  describer.precision = fp.description.int8 && net.has_int8() ? kernels::Precision::kInt8 : kernels::Precision::kFp32;
  kernels::Workspace ws(net, 64);
  describer.workspace = &ws;
  Localizer loc(localizer);
  std::vector<RealLocalization> out;
  SegmentBatch batch;
  for (size_t g = 0; g < groups.size(); ++g) {
    const ScanGroup& group = *groups[g];
    // Segment ids unique across robots, as the daemon's front ends number them.
    FrontEnd fe(fp, static_cast<int>(g), (static_cast<SegmentId>(g) << 40) + 1);
    const Eigen::Isometry3d first_inv = group.poses.front().inverse();
    for (size_t k = 0; k < group.scans.size(); ++k) {
      // Groups far apart in time: no rate limit or same-robot gap holds one back.
      const StampedPose pose{1000.0 * double(g) + 0.1 * double(k), first_inv * group.poses[k]};
      const FrameResult& r = fe.process(group.scans[k], pose);
      make_batch(r, fe, static_cast<int>(g), pose, describer, &batch);
      for (const Localization& l : loc.process(batch))
        out.push_back({static_cast<size_t>(l.source_robot), static_cast<size_t>(l.target_robot), l.pairs, l.transform});
    }
  }
  return out;
}

Result<RealEvaluation> evaluate_real(const std::vector<std::string>& dirs, const Config& config,
                                     const kernels::Network& net, const RealEvalOptions& options,
                                     const std::function<void(const std::string&)>& log) {
  const auto say = [&](const std::string& m) { if (log) log(m); };
  RealEvaluation ev;
  ev.decimate = options.decimate;
  FrontEndParams params = config.front_end;
  params.filter.decimate = options.decimate && config.front_end.filter.decimate;
  params.description.keep_view_points = true;
  FrontEndParams segmenting = params;
  segmenting.description.descriptor = DescriptionParams::Descriptor::kEigen;  // the network describes below
  segmenting.description.turns = 1;
  ev.semantics_precision =
      config.front_end.description.int8 && net.has_int8() ? kernels::Precision::kInt8 : kernels::Precision::kFp32;

  // Segments of every labelled set, one run per scan group; tracks of the unlabelled ones.
  std::vector<RealSet> sets;
  for (const auto& dir : dirs) {
    auto set = read_real_set(dir);
    if (!set) return Error{set.error()};
    say(dir + ": " + real_kind_name(set->kind) + ", " + std::to_string(set->groups.size()) + " scan group(s)");
    RealSetResult r;
    r.dir = dir;
    r.kind = set->kind;
    if (set->kind == RealKind::kUnlabelled) {
      std::vector<PointCloud> scans;
      for (auto& g : set->groups)
        for (auto& c : g.scans) scans.push_back(std::move(c));
      set->groups.clear();
      const dataset::Dataset t = track_segments_with_odometry(scans, segmenting, config.odometry.icp);
      const Inputs in = network_inputs(t);
      r.tracked_segmap = track_ranks(t, describe(net, kernels::Precision::kFp32, in, t, options.turns.front()));
      r.tracked_eigen = track_ranks(t, eigen_descriptors(t));
    } else {
      for (const auto& g : set->groups) {
        r.runs.push_back(static_cast<uint16_t>(ev.segments.data.sources.size()));
        segment_group(g, segmenting, &ev.segments);
      }
    }
    ev.sets.push_back(std::move(r));
    sets.push_back(std::move(*set));
  }
  const dataset::Dataset& data = ev.segments.data;
  say(std::to_string(data.observations.size()) + " segments of labelled scans");

  const Inputs in = network_inputs(data);
  for (int t : options.turns) {
    ev.descriptors.push_back({"segmap_t" + std::to_string(t), describe(net, kernels::Precision::kFp32, in, data, t)});
    if (net.has_int8())
      ev.descriptors.push_back({"segmap_int8_t" + std::to_string(t), describe(net, kernels::Precision::kInt8, in, data, t)});
  }
  ev.descriptors.push_back({"eigen", eigen_descriptors(data)});

  std::vector<uint8_t> predicted(data.observations.size());
  const Descriptors aligned = describe(net, ev.semantics_precision, in);
  for (size_t i = 0; i < predicted.size(); ++i) {
    float logits[kernels::kSemanticClasses];
    net.classify(aligned.row(i), 1, logits);
    predicted[i] = static_cast<uint8_t>(std::max_element(logits, logits + kernels::kSemanticClasses) - logits);
  }
  for (size_t k = 0; k < ev.sets.size(); ++k) {
    RealSetResult& r = ev.sets[k];
    if (r.kind == RealKind::kUnlabelled) continue;
    add_semantics(ev.segments, predicted, r.runs, &r.semantics);
    add_semantics(ev.segments, predicted, r.runs, r.kind == RealKind::kBoxes ? &ev.boxes : &ev.semantickitti);
    if (r.kind != RealKind::kRevisit) continue;
    std::vector<uint16_t> distractors;
    for (size_t o = 0; o < ev.sets.size(); ++o)
      if (o != k) distractors.insert(distractors.end(), ev.sets[o].runs.begin(), ev.sets[o].runs.end());
    r.truth = revisit_truth(ev.segments, r.runs[0], r.runs[1], distractors, options.revisit);
    for (const auto& n : ev.descriptors) r.retrieval.push_back(revisit_retrieval(r.truth, n.desc));
  }

  struct GroupRef {
    size_t set, group;
  };
  std::vector<GroupRef> order;
  for (int later = 0; later < 2; ++later)
    for (size_t k = 0; k < sets.size(); ++k)
      for (size_t g = 0; g < sets[k].groups.size(); ++g)
        if ((sets[k].kind == RealKind::kRevisit && g == 1) == (later == 1)) order.push_back({k, g});
  std::vector<const ScanGroup*> groups;
  for (const auto& r : order) groups.push_back(&sets[r.set].groups[r.group]);
  for (const auto& l : localize_groups(groups, params, config.localization, net)) {
    const GroupRef src = order[l.source], dst = order[l.target];
    RealLocated out;
    out.source = groups[l.source]->name;
    out.target = groups[l.target]->name;
    out.pairs = l.pairs;
    out.same_set = src.set == dst.set;
    out.truth_known = out.same_set && sets[src.set].kind == RealKind::kRevisit;
    if (out.truth_known) {
      // The passes' first poses in the set's common frame.
      const auto& g = sets[src.set].groups;
      const Eigen::Isometry3d truth = g[dst.group].poses.front().inverse() * g[src.group].poses.front();
      const PoseError err = pose_error(l.transform, truth);
      out.translation_error_m = err.translation_m;
      out.rotation_error_deg = err.rotation_deg;
      out.is_true = err.is_true();
    }
    ev.localizations.push_back(out);
  }
  return ev;
}

}  // namespace segmap::eval
