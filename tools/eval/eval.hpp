#pragma once
// The paper's evaluation (reference §11.2, §12), on a dataset with ground-truth
// objects: retrieval ROC/AUC over view pairs, neighbours needed vs segment
// completeness, reconstruction quality, semantics accuracy.
#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "core/common/point_cloud.hpp"
#include "core/description/preprocess.hpp"
#include "core/odometry/icp_odometry.hpp"
#include "core/pipeline/front_end.hpp"
#include "segmap/kernels/inference.hpp"
#include "tools/dataset/dataset.hpp"

namespace segmap::eval {

// Descriptors of views, row-major n x dim.
struct Descriptors {
  int dim = 0;
  std::vector<float> values;
  const float* row(size_t i) const { return values.data() + i * static_cast<size_t>(dim); }
};

// The L2 distance of two descriptors of n values.
float l2(const float* a, const float* b, int n);

// The network inputs of every view (no augmentation), with their alignments.
struct Inputs {
  std::vector<kernels::SegmentGrid> grids;
  std::vector<Alignment> alignments;
};
Inputs network_inputs(const dataset::Dataset& d);
Descriptors describe(const kernels::Network& net, kernels::Precision precision, const Inputs& in);
// The same with each view's descriptor the mean over `turns` turns about z
// (core/description/turns.hpp), as the front end describes with
// description.turns; `in` must be network_inputs(d). turns = 1: describe(in).
Descriptors describe(const kernels::Network& net, kernels::Precision precision, const Inputs& in,
                     const dataset::Dataset& d, int turns);
Descriptors eigen_descriptors(const dataset::Dataset& d);
// Each value's mean and spread over these descriptors taken out: the eigen
// features standardised on the evaluation data itself, the most that
// standardising (which a SegMap model does on its training views) can give them.
Descriptors standardized(Descriptors d);
// Each value divided by its spread within the classes of a training set (its
// descriptors `training` and their classes, -1: none): the scale SegMap's
// export learns for its descriptor (kernels::standardize_descriptor), given to
// another descriptor so that a comparison does not credit the network with
// what the learned scale alone does. A value without spread is left as is.
Descriptors scaled_within_classes(Descriptors d, const Descriptors& training, const std::vector<int>& classes);

// Positives: every pair of views of two corresponding sequences
// (dataset::correspondences: the same object on different passes,
// overlapping), computed once by the caller and shared by every descriptor.
// Negatives: `negatives_per_positive` random view pairs whose centroids are
// more than `min_negative_distance_m` apart, drawn from `seed` (the same pairs
// for every descriptor).
struct RocParams {
  size_t negatives_per_positive = 1000;
  double min_negative_distance_m = 20.0;
  uint64_t seed = 54321;
  int curve_points = 200;
};
struct Roc {
  double auc = 0;
  size_t positives = 0, negatives = 0;
  std::vector<double> fpr, tpr;  // on thresholds of the L2 distance
  // The positives by the completeness (points / its sequence's last view's) of
  // the less complete view of the pair, in quarters (upper edges 0.25 ... 1),
  // each against all negatives: which views hold the AUC down.
  std::vector<size_t> quarter_positives;
  std::vector<double> quarter_auc;
};
Roc roc(const dataset::Dataset& d, const Descriptors& desc, const dataset::SequencePairs& correspondences,
        const RocParams& params = {});
// AUC from the two distance samples: P(d_pos < d_neg) + P(equal) / 2.
double auc_of(std::vector<float> positive, const std::vector<float>& negative);
// The ROC curve of the two distance samples at `points` thresholds, from (0, 0) to (1, 1).
void roc_curve(std::vector<float> positive, std::vector<float> negative, int points, std::vector<double>* fpr,
               std::vector<double>* tpr);

// Reference §12.5: references are the last views of all sequences; for every
// view of a sequence in `correspondences`, the rank (1 = nearest) of the first
// reference that belongs to a corresponding sequence, the view's own
// sequence not counted; completeness = points / points of its sequence's last view.
struct RankSample {
  double completeness = 0;
  size_t rank = 0;
};
std::vector<RankSample> neighbours_needed(const dataset::Dataset& d, const Descriptors& desc,
                                          const dataset::SequencePairs& correspondences);

// Reference §11.2, its two directions kept apart so that a low score says
// whether the decoder misses parts of the segment or invents parts.
struct ReconstructionMatch {
  double original_covered = 0;   // fraction of original points with a decoded point within the radius
  double decoded_supported = 0;  // fraction of decoded points with an original point within the radius
  double score() const { return 0.5 * (original_covered + decoded_supported); }
};
ReconstructionMatch reconstruction_match(const std::vector<Eigen::Vector3f>& original,
                                         const std::vector<Eigen::Vector3f>& decoded, float radius);
// The paper's score: the mean of the two directions. Empty clouds score 0.
double reconstruction_score(const std::vector<Eigen::Vector3f>& original, const std::vector<Eigen::Vector3f>& decoded,
                            float radius);

// Real scans without poses: each scan is segmented on its own and a segment
// is followed from scan to scan by its centroid (nearest within
// `max_step_m`, sizes within a factor 1.6). Observation `object` = track
// (1-based), `run` = scan index; every observation is its own sequence.
dataset::Dataset track_segments(const std::vector<PointCloud>& scans, const FrontEndParams& params,
                                double max_step_m = 1.0);

// The same real scans accumulated by the front end on poses from ICP
// odometry: a track is one persistent segment id, its views the
// observations (run = scan index, points in the odometry frame).
dataset::Dataset track_segments_with_odometry(const std::vector<PointCloud>& scans, const FrontEndParams& params,
                                              const IcpOdometryParams& icp);

// For every view of a track seen in 2+ scans: the rank (1 = nearest) of the
// nearest view of the same track in another scan among the views of other scans.
struct TrackRanks {
  size_t tracks = 0, views = 0;
  double median_rank = 0, top1 = 0, top5 = 0, mean_reciprocal_rank = 0;
};
TrackRanks track_ranks(const dataset::Dataset& tracks, const Descriptors& desc);

}  // namespace segmap::eval
