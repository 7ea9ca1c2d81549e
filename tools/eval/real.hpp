#pragma once
// The descriptor on real scans: segments of real LiDAR scans with their ground
// truth (SemanticKITTI point labels, or KITTI object boxes turned into point
// labels), the semantics head against it, and retrieval between the two
// passes of a real revisit with other real scans as distractors.
#include <array>
#include <cstdint>
#include <functional>
#include <map>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "core/common/point_cloud.hpp"
#include "core/common/result.hpp"
#include "core/config/config.hpp"
#include "core/pipeline/front_end.hpp"
#include "core/pipeline/localizer.hpp"
#include "segmap/kernels/inference.hpp"
#include "tools/dataset/dataset.hpp"
#include "tools/eval/eval.hpp"

namespace segmap::eval {

// SemanticKITTI's name of a class id ("car", "building"; "class N" when not one of its ids).
std::string kitti_class_name(uint16_t kitti_class);

// What a folder of real scans holds, told by its layout:
//  revisit:    a/ and b/, KITTI-layout folders (labels/ and poses.txt) whose poses place both in one
//              frame: one place passed twice, b the later pass;
//  boxes:      the KITTI object layout (velodyne/, label_2/, calib/; or those under training/);
//  labelled:   a KITTI-layout folder with labels/ for some or all scans, or .bin scans with NAME.label beside them;
//  unlabelled: .pcd, .ply or .bin scans (a folder or a KITTI layout) without labels.
enum class RealKind { kRevisit, kBoxes, kLabelled, kUnlabelled };
const char* real_kind_name(RealKind kind);

// Scans that go through one front end: a sequence on its poses, or one scan alone at the identity.
struct ScanGroup {
  std::string name;
  std::vector<PointCloud> scans;  // labels per point where known; empty where the scan has none
  std::vector<Eigen::Isometry3d> poses;
};

struct RealSet {
  std::string dir;
  RealKind kind = RealKind::kUnlabelled;
  std::vector<ScanGroup> groups;  // revisit: two, the earlier pass (a) first
};
// Errors name the file and what is wrong with it.
Result<RealSet> read_real_set(const std::string& dir);

// KITTI object labels (label_2/NNNNNN.txt, calib/NNNNNN.txt) as SemanticKITTI
// point labels: a point inside a box takes its type's class (Car 10, Van and
// Misc 20 other-vehicle, Truck 18, Tram 16, Pedestrian and Person_sitting 30,
// Cyclist 31) with the box's line number as instance; every other point 0
// (unlabelled: the boxes cover the front camera's view and things only).
// `margin_m` widens each box on every side.
Result<std::vector<uint32_t>> labels_from_boxes(const PointCloud& scan, const std::string& label_file,
                                                const std::string& calib_file, double margin_m = 0.1);

// Segments of real scans, one observation per segment: its last view once its
// group's scans are all in (run = the group's index in the order segmented,
// points in the group's frame, sequence = the observation's index).
inline constexpr uint8_t kUnknownSemantic = 255;
struct RealSegments {
  dataset::Dataset data;
  std::vector<uint32_t> label;   // the majority SemanticKITTI label (class | instance << 16) of the view's voxels
  std::vector<uint16_t> kitti_class;  // the majority class of its voxels
  std::vector<float> purity;     // the share of its voxels carrying that class
  std::vector<uint8_t> truth;    // the semantics head's class of kitti_class; kUnknownSemantic when unlabelled or outlier
};
void segment_group(const ScanGroup& group, const FrontEndParams& params, RealSegments* out);

// The ground truth of one revisit (run_a the earlier pass, run_b the later).
// A pair of a segment of b and one of a is positive when both carry the same
// thing instance (class and instance id), or, for stuff (instance 0), the
// same class with each segment having at least `min_overlap` of its points
// within `overlap_radius_m` of the other's under the true pose. A pair that
// overlaps less than that, or one thing's segments that overlap without
// sharing the instance, is neither (left out of AUC and ranks); every other
// pair, and every pair with a distractor's segment, is negative.
struct RevisitParams {
  double overlap_radius_m = 0.3;  // three local-map voxels, as the simulated evaluation's correspondences
  double min_overlap = 0.33;      // of each segment's points (the reference script's hull test)
  bool IsValid(std::string* error) const;
};
struct RevisitTruth {
  std::vector<size_t> later;       // the segments of b (observation indices)
  std::vector<size_t> database;    // the segments of a, then the distractors'
  // Per segment of b: the database entries that are its positives, and those left out.
  std::vector<std::vector<size_t>> positives, left_out;
};
RevisitTruth revisit_truth(const RealSegments& s, uint16_t run_a, uint16_t run_b,
                           const std::vector<uint16_t>& distractor_runs, const RevisitParams& params = {});

// Retrieval on one revisit by one descriptor: AUC over all scored pairs, and
// for every segment of b with a positive (a query) the rank (1 = nearest) of
// its nearest positive among the database entries not left out.
struct RevisitRetrieval {
  size_t queries = 0, database = 0, positives = 0, negatives = 0;
  double auc = 0, top1 = 0, top5 = 0, median_rank = 0, mean_reciprocal_rank = 0;
  size_t max_rank = 0;
  std::vector<size_t> ranks;      // per query, in RevisitTruth::later's order
  std::vector<double> fpr, tpr;
};
RevisitRetrieval revisit_retrieval(const RevisitTruth& truth, const Descriptors& desc);

// The semantics head against the truth: rows truth other/vehicle/building,
// columns predicted; per SemanticKITTI class the predicted counts; segments
// without truth counted apart.
struct SemanticsReport {
  std::array<std::array<size_t, 3>, 3> confusion{};
  std::map<uint16_t, std::array<size_t, 3>> by_class;
  size_t unknown = 0;
  std::array<size_t, 3> unknown_predicted{};
  size_t scored() const;
  double accuracy() const;
  double recall(int truth) const;                   // of the truth class, called it
  double called_vehicle(int truth) const;           // of the truth class, called vehicle
};
// `predicted`: one semantics class per observation; only observations whose run is in `runs` count.
void add_semantics(const RealSegments& s, const std::vector<uint8_t>& predicted, const std::vector<uint16_t>& runs,
                   SemanticsReport* report);

// The product's localization path on real scans: every group is one robot of
// one Localizer, in the given order, each in its own frame (its first pose the
// identity); the front end describes with `net` as `front_end.description`
// says (turns, int8) and make_batch hands the batches over. `transform` of
// each localization maps the source group's frame into the target's.
struct RealLocalization {
  size_t source = 0, target = 0;  // indices into `groups`
  size_t pairs = 0;
  Eigen::Isometry3d transform = Eigen::Isometry3d::Identity();
};
std::vector<RealLocalization> localize_groups(const std::vector<const ScanGroup*>& groups,
                                              const FrontEndParams& front_end, const LocalizerParams& localizer,
                                              const kernels::Network& net);

// The whole real-data evaluation of `dirs` (read_real_set's kinds). Segments
// come from the configuration's front end at full density unless `decimate`
// (one real scan at the KITTI decimation gives a handful); the network's
// descriptors per turns in `turns` and per precision (fp32, and int8 where
// the model has it), the eigen features beside them; semantics on the aligned
// descriptor at the configuration's precision (description.int8), as the
// front end classifies. Each revisit's database is its earlier pass and every
// other labelled set's segments. Localization runs the product's path with
// the configuration as it is (its turns and precision) over every scan
// group, the revisits' later passes last so that they meet the whole map.
struct RealEvalOptions {
  bool decimate = false;
  std::vector<int> turns = {1, 8};
  RevisitParams revisit;
};
struct NamedDescriptors {
  std::string name;  // "segmap_t1", "segmap_int8_t8", "eigen"
  Descriptors desc;
};
struct RealSetResult {
  std::string dir;
  RealKind kind = RealKind::kUnlabelled;
  std::vector<uint16_t> runs;  // its scan groups' runs in RealEvaluation::segments
  SemanticsReport semantics;
  // Revisits only: the ground truth and the retrieval per descriptor (RealEvaluation::descriptors' order).
  RevisitTruth truth;
  std::vector<RevisitRetrieval> retrieval;
  // Unlabelled sets only: segments tracked across the scans on ICP odometry.
  TrackRanks tracked_segmap, tracked_eigen;
};
struct RealLocated {
  std::string source, target;  // scan group names
  size_t pairs = 0;
  bool same_set = false;
  bool truth_known = false;  // a revisit's later pass on its earlier one
  double translation_error_m = 0, rotation_error_deg = 0;
  bool is_true = false;      // within the truth's 1 m and 2 degrees (PoseError::is_true)
};
struct RealEvaluation {
  bool decimate = false;
  kernels::Precision semantics_precision = kernels::Precision::kFp32;
  RealSegments segments;
  std::vector<NamedDescriptors> descriptors;
  std::vector<RealSetResult> sets;
  SemanticsReport semantickitti, boxes;  // pooled over the sets of each kind of truth
  std::vector<RealLocated> localizations;
};
Result<RealEvaluation> evaluate_real(const std::vector<std::string>& dirs, const Config& config,
                                     const kernels::Network& net, const RealEvalOptions& options = {},
                                     const std::function<void(const std::string&)>& log = {});

}  // namespace segmap::eval
