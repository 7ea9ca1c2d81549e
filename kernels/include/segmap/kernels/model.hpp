#pragma once
// The SegMap network's weights and the model file that holds them.
//
// Architecture (reference §7, channels last, grids x-major):
//   encoder  conv1 3x3x3 1->32 +ReLU, maxpool 2, conv2 3x3x3 32->64 +ReLU, maxpool 2,
//            conv3 3x3x3 64->64 +ReLU, flatten (x, y, z, c) = 16384 ++ 3 scales,
//            dense1 16387->512 +ReLU, [batch norm folded into dense2], dense2 512->D +ReLU = descriptor
//   semantics dense 64->64 +ReLU, dense 64->3 (logits: other, car, building)
//   decoder  dense D->8192 +ReLU, reshape 8x8x4x32, deconv 3x3x3 stride 2 32->32 +ReLU,
//            deconv stride 2 32->32 +ReLU, deconv stride 1 32->1 + sigmoid (no deconv biases)
// Convolutions are "same". A stride-2 transposed convolution maps input i to
// outputs 2i + k (k = 0, 1, 2; the TensorFlow SAME convention), a stride-1 one
// to i + k - 1. Weights: conv/deconv [kx][ky][kz][cin][cout], dense [in][out].
//
// File format, version 1, little-endian (docs/model-format.md):
//   "SEGMAPNN" | u32 version | u32 tensor count | tensor table | payload | u32 CRC-32 of all before it
//   table entry: u16 name length, name, u8 dtype (1 = f32, 2 = int8), u8 rank, u32 dims[rank], u64 offset, u64 bytes
//   int8 models add q.{conv2,conv3,dense1}.{w (int8), w_scale, in_scale}
//   standardised descriptors add enc.descriptor.{mean,scale}
#include <array>
#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "segmap/kernels/aligned.hpp"

namespace segmap::kernels {

struct DenseLayer {
  int in = 0, out = 0;
  std::vector<float> w;  // [in][out]
  std::vector<float> b;  // [out], empty for none
};

struct ConvLayer {
  int cin = 0, cout = 0;
  std::vector<float> w;  // [3][3][3][cin][cout]
  std::vector<float> b;  // [cout], empty for none
};

// An int8 layer: weights symmetric per output channel, input activations
// unsigned 7-bit (0..127, so AVX2's vpmaddubsw pair sums cannot saturate)
// with one scale from a calibration set: a ~= q * in_scale.
struct Int8Layer {
  int taps = 0, cin = 0, cout = 0;
  std::vector<int8_t> w;        // [taps][cin][cout]
  std::vector<float> w_scale;   // [cout]
  float in_scale = 1.f;
  // Derived when the model is prepared: w packed [taps][cin/4][cout][4] (dense1:
  // [cout/64][cin/4][64][4], one 64-output tile after another) for
  // the dot-product instructions, and in_scale * w_scale per output.
  AlignedVector<int8_t> packed;
  std::vector<float> multiplier;
};

struct Model {
  int descriptor_size = 64;
  ConvLayer conv1, conv2, conv3;
  DenseLayer dense1, dense2;           // encoder
  DenseLayer sem1, sem2;               // semantics head
  DenseLayer dec_dense;                // decoder
  ConvLayer deconv1, deconv2, deconv3;
  // Optional int8 encoder (conv2, conv3, dense1's 16384 conv inputs; the rest stays fp32).
  bool has_int8 = false;
  Int8Layer q_conv2, q_conv3, q_dense1;
  // Optional standardisation of the descriptor (both empty, or D values each):
  // descriptor = (ReLU(dense2) - mean) / scale, the mean and spread of each
  // value over training views (standardize_descriptor; the trainer's export
  // takes the spread within the training classes). Without it, a value that
  // varies little weighs as much in the L2 distance as its raw size says;
  // with it, each counts by how far it moves relative to its own spread.
  // sem1 and dec_dense take the standardised descriptor (folded in).
  std::vector<float> descriptor_mean, descriptor_scale;
};

// descriptors (n x D) = (d - mean) / scale in place; nothing for a model without standardisation.
void standardize(const Model& m, float* descriptors, int n);

// Fills packed and multiplier of every int8 layer (after loading or quantising).
void prepare_int8(Model* m);

inline constexpr int kSemanticClasses = 3;  // 0 other, 1 car, 2 building

// Xavier-uniform weights and small random biases: the network's shapes, for
// tests and benchmarks until a trained model exists.
Model random_model(uint64_t seed, int descriptor_size = 64);

// Checks every layer's shape against the architecture; false with a reason.
bool validate(const Model& m, std::string* error);

bool save_model(const Model& m, const std::string& path, std::string* error);
// `file_crc`, when given, gets the CRC-32 the file ends with: the model's
// identity (a map records it beside its descriptors). A CRC over the whole
// file including that checksum would be the same constant for every file.
bool load_model(const std::string& path, Model* m, std::string* error, uint32_t* file_crc = nullptr);
// The same parser over bytes in memory; `name` labels the errors.
bool parse_model(const std::string& bytes, const std::string& name, Model* m, std::string* error,
                 uint32_t* file_crc = nullptr);

}  // namespace segmap::kernels
