#pragma once
// Descriptor inference: describe (grids + scales -> descriptors), decode
// (descriptors -> occupancy probabilities), classify (descriptors -> semantic
// logits), on a run-time chosen instruction set.
//
// The encoder uses the input's structure: the grid is binary and ~3 % occupied,
// so every activation whose receptive field holds no occupied voxel equals the
// response to an empty grid, computed once per model ("background"). conv1
// scatters from occupied voxels; conv2 and conv3 add, to the background's
// pre-activation, only the contributions of pooled cells that differ from the
// background; dense1 skips zero inputs and is batched across segments so its
// 33.6 MB of weights stream once per batch.
//
// A const Network is shared by threads; each thread owns a Workspace (all
// buffers allocated up front: the hot path does not allocate).
#include <memory>
#include <string>
#include <vector>

#include "segmap/kernels/cpu_features.hpp"
#include "segmap/kernels/model.hpp"
#include "segmap/kernels/network_input.hpp"

namespace segmap::kernels {

enum class Isa { kScalar, kAvx2, kAvx2Vnni, kAvx512 };
enum class Precision { kFp32, kInt8 };  // int8 needs a model with int8 layers (quantize_model)
const char* isa_name(Isa isa);
bool isa_supported(Isa isa, const CpuFeatures& cpu);
// SEGMAP_ISA=scalar|avx2|avx2vnni|avx512 forces a path (false with a reason when unknown, or
// when this CPU lacks it); otherwise the best path this CPU runs.
bool select_isa(Isa* isa, std::string* error);
std::vector<Isa> supported_isas();

// The network's response to an empty grid, per layer (see above).
struct Background {
  std::vector<float> conv1;      // [32]: conv1 output (= pool1 output) everywhere
  std::vector<float> conv2_pre;  // [16*16*8][64] pre-activation; differs near the borders (zero padding)
  std::vector<float> conv2;      // ReLU of it
  std::vector<float> pool2;      // [8*8*4][64]
  std::vector<float> conv3_pre;  // [8*8*4][64]
  std::vector<float> conv3;
  // The int8 network's empty-grid response (present when the model has int8 layers).
  std::vector<uint8_t> q_pool1;  // [32] quantised conv2 input
  std::vector<float> q_conv2;    // [16*16*8][64]
  AlignedVector<int32_t> q_conv2_acc;  // [16*16*8][64] its integer accumulators (before requantisation)
  AlignedVector<int32_t> q_conv2_tap;  // [27][64] one tap's share of them: W2[tap] . q_pool1
  std::vector<uint8_t> q_pool2;  // [8*8*4][64] quantised conv3 input
  std::vector<float> q_conv3;    // [8*8*4][64]
  AlignedVector<int32_t> q_conv3_acc;  // [8*8*4][64] its integer accumulators
  AlignedVector<int32_t> q_conv3_off;  // [27][64] 128 * the tap's weight sums (inputs shifted by 128)
};

class Network;

class Workspace {
 public:
  Workspace(const Network& net, int max_batch);
  ~Workspace();
  Workspace(const Workspace&) = delete;
  Workspace& operator=(const Workspace&) = delete;
  int max_batch() const { return max_batch_; }

 private:
  friend class Network;
  struct Buffers;
  std::unique_ptr<Buffers> b_;
  int max_batch_;
};

class Network {
 public:
  explicit Network(Model model);
  const Model& model() const { return model_; }
  const Background& background() const { return background_; }
  int descriptor_size() const { return model_.descriptor_size; }

  bool has_int8() const { return model_.has_int8; }
  // out: n x descriptor_size (any n; processed in batches of ws->max_batch()).
  // kInt8 on a model without int8 layers runs fp32: check has_int8() first.
  void describe(Isa isa, Precision precision, const SegmentGrid* grids, int n, float* out, Workspace* ws) const;
  // out: n x kGridVoxels probabilities (x-major, z fastest).
  void decode(Isa isa, const float* descriptors, int n, float* out, Workspace* ws) const;
  // logits: n x kSemanticClasses.
  void classify(const float* descriptors, int n, float* logits) const;

 private:
  Model model_;
  Background background_;
};

// The truth for the tests: the architecture as dense plain loops.
void reference_describe(const Model& m, const SegmentGrid& grid, float* out);
void reference_decode(const Model& m, const float* descriptor, float* out);
void reference_classify(const Model& m, const float* descriptor, float* logits);
// The int8 network as dense loops (integer accumulation, the paths' requantisation).
void reference_describe_int8(const Model& m, const SegmentGrid& grid, float* out);

// Adds int8 layers: weights per output channel, activation scales from the
// largest activation each layer sees on the calibration grids.
void quantize_model(Model* m, const std::vector<SegmentGrid>& calibration);
// Standardises the descriptor (Model::descriptor_mean / descriptor_scale): each
// value's mean over `views` (plain training views) taken out and its spread
// divided out, the inverse folded into the semantics head and the decoder, so
// that they decode and classify as before. The spread is over all views when
// `classes` is empty; given one class per view (-1: none), it is the spread
// within classes (pooled over the classes' views about their class's mean):
// a value then counts in the L2 distance by how far it moves between segments
// relative to how far it moves among the views of one segment, the part of
// its variation that retrieval must ignore. Applied again, it composes. False
// with a reason for fewer than 2 views, `classes` not one per view, or no
// class with 2 views.
bool standardize_descriptor(Model* m, const std::vector<SegmentGrid>& views, const std::vector<int>& classes,
                            std::string* error);
// Per value of n descriptors of `dim` values (row after row): mean and spread
// (population standard deviation), accumulated in double.
void descriptor_moments(const float* d, size_t n, int dim, std::vector<double>* mean, std::vector<double>* spread);
// Per value: the spread within classes, sqrt(sum over rows of (d - its
// class's mean)^2 / (rows - classes)), over the rows of classes with at least
// 2 rows (class < 0: not counted). Returns rows - classes (0: no class with 2
// rows, spread all 0).
size_t within_class_spread(const float* d, const int* classes, size_t n, int dim, std::vector<double>* spread);
// Background maps from the reference layers (used by Network and by tests).
Background compute_background(const Model& m);

// Multiply-accumulates per segment of the dense network (for benchmarks).
inline constexpr double kEncoderMacs = 32.0 * 32 * 16 * 27 * 32 + 16.0 * 16 * 8 * 27 * 32 * 64 +
                                       8.0 * 8 * 4 * 27 * 64 * 64 + 16387.0 * 512 + 512.0 * 64;
// (transposed convolutions counted per input voxel and tap, as the dense count)
inline constexpr double kDecoderMacs = 64.0 * 8192 + 8.0 * 8 * 4 * 27 * 32 * 32 + 16.0 * 16 * 8 * 27 * 32 * 32 +
                                       32.0 * 32 * 16 * 27 * 32;

}  // namespace segmap::kernels
