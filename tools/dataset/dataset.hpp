#pragma once
// Training and evaluation data for the descriptor (reference §5.5, §12.4):
// segment observation sequences (the views of one segment as it grows), each
// labelled with the ground-truth object it belongs to. A class of the
// paper's N-way classification is one object: all views of all sequences
// (passes, robots) that observed it.
//
// Built from simulated (or SemanticKITTI-labelled) sequences by running the
// front end on the ground-truth poses and giving every view the instance that
// most of its voxels' labelled points carry; or imported from the reference
// implementation's segmappy CSV databases (§13.2), where classes come from
// merge events and match groups instead.
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "core/common/result.hpp"
#include "core/io/recording.hpp"
#include "core/pipeline/front_end.hpp"

namespace segmap::dataset {

// The semantics head's classes (reference §7.4); kUnknownSemantic: views of
// unlabelled data, which the semantics head neither trains nor is scored on.
enum Semantic : uint8_t { kOtherClass = 0, kVehicle = 1, kBuilding = 2, kUnknownSemantic = 255 };
// SemanticKITTI class id -> semantics head class.
uint8_t semantic_of_kitti_class(uint16_t kitti_class);

struct Observation {
  uint32_t sequence = 0;  // one segment of one run before merges (dense, unique in the dataset)
  uint32_t view = 0;      // index within the sequence, growing
  uint32_t object = 0;    // ground-truth object; 0 = none (ground, mixed, unlabelled)
  uint8_t semantic = kOtherClass;
  uint16_t run = 0;       // index of the source the sequence came from
  double time = 0.0;      // seconds, the run's clock
  Eigen::Vector3f centroid = Eigen::Vector3f::Zero();  // world frame
  std::vector<Eigen::Vector3f> points;                 // world frame (voxel centroids)
};

struct Dataset {
  std::vector<std::string> sources;        // one per run
  std::vector<Observation> observations;   // sequences contiguous, views in order
};

struct BuildParams {
  FrontEndParams front_end;
  // A view takes its object's id only when at least this fraction of its
  // voxels carry that object's label (else object 0).
  double min_purity = 0.8;
  size_t min_points = 30;  // views smaller than this are not kept
  bool IsValid(std::string* error) const;
};

// Runs the front end over one KITTI-layout folder with labels and
// ground-truth poses (poses.txt); appends the views to `out` as run `run`.
// Object ids are the labels' instance ids, offset by `object_offset` so that
// runs of different worlds do not collide (runs of one world share ids).
Status build_from_sequence(const std::string& dir, uint16_t run, uint32_t object_offset, const BuildParams& params,
                           Dataset* out, const std::function<void(size_t, size_t)>& progress = {});

// build_from_sequence over several folders: robot folders of one simulated
// world (the same world.json) share object ids; every other folder is a world
// of its own. `progress(folder, scan, scans)`.
Status build_from_folders(const std::vector<std::string>& dirs, const BuildParams& params, Dataset* out,
                          const std::function<void(size_t, size_t, size_t)>& progress = {});

// A dataset file (SEGMAPDS) as it is, or a labelled robot folder built with default parameters.
Result<Dataset> load_or_build(const std::string& path, const BuildParams& params);

// The dataset file: "SEGMAPDS" | u32 version | sources | observations | CRC-32.
Status save_dataset(const Dataset& d, const std::string& path);
Result<Dataset> load_dataset(const std::string& path);

// Reads a segmappy database folder: segments_database.csv (required),
// labels_database.csv, matches_database.csv, merge_events_database.csv and
// timestamps (optional). Objects are the connected components of merges and
// match groups; every segment id becomes one sequence.
Result<Dataset> import_segmappy(const std::string& folder);

// Appends b's runs and observations to a, renumbering sequences and runs.
void append(Dataset* a, Dataset b);

// Ground-truth correspondence of two sequences (reference §12.2): views of the
// same object whose last views lie where the other's do. The paper keeps pairs
// of segments with centroids <= 3 m apart whose convex hulls overlap by >= 0.3
// of their union; the hulls of the near-planar facade segments that most
// building views are (a few centimetres thick) make that volume test noise, so
// the overlap is measured on the points, as the reference script's test of
// both hulls: each last view has at least `min_overlap` of its points within
// `overlap_radius_m` of the other's. Without the geometric test, two segments
// of one building (another facade, another wing) counted as the same: on the
// evaluation world 557 of 673 pairs were buildings', 95 of all pairs overlap.
struct CorrespondenceParams {
  double min_gap_s = 60.0;              // what makes two sequences of one run different passes (reference: 60 s)
  double max_centroid_distance_m = 3.0; // between the last views' centroids (paper)
  double min_overlap = 0.33;            // of each last view's points (reference script: 0.33 of each hull)
  double overlap_radius_m = 0.3;        // three local-map voxels: two passes sample a surface at other places
  bool IsValid(std::string* error) const;
};
// Only the object and the passes: two sequences of one object, wherever they lie.
CorrespondenceParams same_object_correspondence();

// Which observations form one class (-1: dropped).
enum class ClassBy {
  object,   // all views of a ground-truth object (every pass, every part of a building)
  segment,  // reference §12.4: a segment's views, joined with the segments its last view
            // overlaps (the same object on another pass, or split from it on this one)
};
bool parse_class_by(const std::string& name, ClassBy* by);  // false: not a name
const char* class_by_name(ClassBy by);

// Class of every observation (-1: dropped): groups with >= min_class_size
// observations, numbered 0..count-1 in order of first appearance. By object,
// views without an object (0) are dropped; by segment, every view counts.
struct Classes {
  std::vector<int> of_observation;
  int count = 0;
};
Classes assign_classes(const Dataset& d, size_t min_class_size = 2, ClassBy by = ClassBy::object);
// The classes of some observations (indices into the dataset), in their order.
std::vector<int> classes_of(const Classes& c, const std::vector<size_t>& observations);

// Reference §12.4 step 9: per class, the sequence with the largest last view
// trains; every other sequence goes to validation with probability `fraction`.
struct Split {
  std::vector<size_t> train, validation;  // observation indices
};
Split split_by_sequence(const Dataset& d, const Classes& c, double fraction, uint64_t seed);

// Per sequence: [begin, end) into observations.
std::vector<std::pair<size_t, size_t>> sequence_ranges(const Dataset& d);

// Pairs (a, b) of sequence indices into sequence_ranges, a < b.
using SequencePairs = std::vector<std::pair<size_t, size_t>>;

// Two sequences observed the same object on different passes (different runs,
// or the same run more than `min_gap_s` apart) and correspond as `params` says.
SequencePairs correspondences(const Dataset& d, const CorrespondenceParams& params = {});

// Without labels (a user's own folders or ROS 2 recordings, io/recording.hpp,
// with poses: a folder's poses.txt, else its odometry): the classes come from
// the data, the reference implementation's way (§12.4). The views of one
// persistent segment are a sequence; sequences join when the front end merged
// their segments, and when their last views correspond under the given poses
// (CorrespondenceParams: the same object on another pass, or split from it on
// this one). A class of at least min_class_views views becomes an object id;
// semantics are kUnknownSemantic.
struct UnlabelledParams {
  BuildParams build;
  CorrespondenceParams correspondence;
  size_t min_class_views = 2;
  bool IsValid(std::string* error) const;
};

struct UnlabelledReport {
  size_t scans = 0, sequences = 0;
  size_t merges = 0;          // sequence pairs the front end merged
  size_t overlaps = 0;        // sequence pairs whose last views correspond, within a pass or across
  size_t across_passes = 0;   // ...of which on other passes
  size_t classes = 0;         // of min_class_views or more views
  size_t classes_across_passes = 0;
};

Status build_unlabelled(const std::vector<std::string>& inputs, const io::RecordingTopics& topics,
                        const UnlabelledParams& params, Dataset* out, UnlabelledReport* report = nullptr,
                        const std::function<void(size_t, size_t, size_t)>& progress = {});

}  // namespace segmap::dataset
