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
  int32_t *map1, *list1;   // 32x32x16 voxels touched by conv1
  float* val1;             // [list1][32]
  int32_t *map2, *list2;   // 16x16x8 pooled cells that differ from the background
  float* delta1;           // [list2][32], non-zero differences packed to the front
  int32_t *index1, *count1;  // their channels [list2][32], and how many
  int32_t *mapd2, *listd2; // 16x16x8 cells conv2 must recompute
  float* c2;               // [listd2][64]
  int32_t *map3, *list3;   // 8x8x4 pooled cells that differ
  float* delta2;           // [list3][64], packed as delta1
  int32_t *index2, *count2;
  int32_t *mapd3, *listd3; // 8x8x4 cells conv3 must recompute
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

struct DecoderScratch {
  float *h, *d1, *d2;  // 8x8x4x32, 16x16x8x32, 32x32x16x32
};

struct PathKernels {
  // conv1 .. conv3 of one grid; writes the flattened 16384 activations to x.
  void (*encode_conv)(const EncoderWeights& w, const uint8_t* occupancy, const EncoderScratch& s, float* x);
  // h[b] = act(bias + x[b] W) for n rows of x (stride sx) into h (stride sh), skipping zero inputs.
  void (*dense_batch)(const DenseView& l, const float* x, int n, int sx, float* h, int sh, bool relu);
  void (*decode)(const DecoderWeights& w, const float* descriptor, const DecoderScratch& s, float* out);
};

PathKernels generic_kernels();
PathKernels avx2_kernels();

}  // namespace segmap::kernels::detail
