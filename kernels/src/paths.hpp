#pragma once
// What the ISA-specific translation units export: plain functions over raw
// pointers. Only path_*.cpp are compiled with ISA flags; they must not share
// inline library code with the rest of the program, or the linker could pick
// their ISA-flagged copies for everyone.
#include <cstdint>

namespace segmap::kernels::detail {

struct EncoderWeights {
  const float *w1, *b1, *w2, *w3;          // conv weights; conv2/conv3 biases live in the background
  const float *bg1, *c2pre, *c2, *p2, *c3pre, *c3;  // background maps
};

// Index maps start (and are left) at -1; lists and values are sized for the worst case.
struct EncoderScratch {
  int32_t* list2;          // 16x16x8 pooled cells that differ from the background
  float* delta1;           // [list2][32], non-zero differences packed to the front
  int32_t *index1, *count1;  // their channels [list2][32], and how many
  int32_t *mapd2, *listd2; // 16x16x8 cells conv2 must recompute
  float* c2;               // [listd2][64]
  int32_t *map3, *list3;   // 8x8x4 pooled cells that differ
  float* delta2;           // [list3][64], packed as delta1
  int32_t *index2, *count2;
  int32_t *mapd3, *listd3; // 8x8x4 cells conv3 must recompute
  int32_t* acc2;           // int8 conv2 accumulators [2048 cells][64] (conv3's by slot [listd3][64])
  int32_t** tap_out;       // int8 conv2, one tap: [list2] the accumulators each input adds to,
  const uint8_t** tap_in;  // and the inputs
  uint32_t* reach2;        // [list2] the taps by which each input reaches an output (bit tap)
  const uint8_t** row2;    // [list2] each input's row in qin1 (conv3: in qd3)
  uint8_t* qd3;            // [list3][64] conv3's input differences from the background, + 128
  uint8_t *qin1, *qin2;    // int8 inputs of conv2 [18x18x10][32] and conv3 [10x10x6][64] with a zero border,
                           // left holding the background
};

struct Int8Weights {
  const int8_t *w2, *w3, *w1;      // packed [taps][cin/4][cout][4]; w1 = dense1's 16384 conv rows, by tile [8][4096][64][4]
  const float *m2, *m3, *m1;       // requantisation multipliers
  const float *b2, *b3;            // conv biases (fp32)
  float inv2, inv3, inv1;          // 1 / input scale of conv2, conv3, dense1
  const uint8_t *p1bg, *p2bg;      // quantised background inputs of conv2 [32] and conv3 [256][64]
  const float *c2bg, *c3bg;        // the int8 network's background outputs
  const int32_t *c2acc, *c2tap;    // conv2's background accumulators [2048][64], one tap's share [27][64]
  const int32_t *c3acc, *c3off;    // conv3's background accumulators [256][64], 128 * tap weight sums [27][64]
  const float *dense1_w, *dense1_b;  // fp32 dense1 (its 3 scale rows)
};

struct DenseView {
  const float* w;  // [in][out]
  const float* b;  // [out]
  int in, out;
};

struct DecoderWeights {
  DenseView dense;
  const float *w1, *w2, *w3;  // deconv weights
};

// Activations with a zero border (they are left zero): a stride-2 transposed
// convolution reads input cell -1, the final stride-1 one cells -1 and n.
struct DecoderScratch {
  float* h;    // dense output 8x8x4x32
  float* hp;   // it with a low border: 9x9x5x32
  float* d1p;  // deconv1 output, low border: 17x17x9x32
  float* d2p;  // deconv2 output, both borders: 34x34x18x32
};

struct PathKernels {
  // conv1 .. conv3 of one grid; writes the flattened 16384 activations to x.
  void (*encode_conv)(const EncoderWeights& w, const uint8_t* occupancy, const EncoderScratch& s, float* x);
  // h[b] = act(bias + x[b] W) for n rows of x (stride sx) into h (stride sh), skipping zero inputs.
  void (*dense_batch)(const DenseView& l, const float* x, int n, int sx, float* h, int sh, bool relu);
  void (*decode)(const DecoderWeights& w, const float* descriptor, const DecoderScratch& s, float* out);
  // int8: conv1 (fp32) .. conv3 into x, like encode_conv.
  void (*encode_conv_int8)(const EncoderWeights& w, const Int8Weights& q, const uint8_t* occupancy,
                           const EncoderScratch& s, float* x);
  // h[b] = ReLU(dense1(x[b])) with int8 conv rows and fp32 scale rows; qx: [n][16384] scratch.
  void (*dense1_int8)(const Int8Weights& q, const float* x, int n, int sx, uint8_t* qx, float* h, int sh);
};

PathKernels generic_kernels();
PathKernels avx2_kernels();
PathKernels avx2vnni_kernels();
PathKernels avx512_kernels();

}  // namespace segmap::kernels::detail
