#pragma once
// The SegMap network in libtorch, for training (reference §7). Layouts are
// chosen so that export is a transpose per layer: the input is N x 1 x X x Y x Z
// (the kernels' x-major grid), the conv output is flattened channels-last
// (x, y, z, c) like the reference, and the decoder's first layer reshapes
// channels-last too.
#include <torch/torch.h>

#include <array>

namespace segmap::train {

struct SegMapNetImpl : torch::nn::Module {
  // classes = 0: the autoencoder baseline (no classification head).
  SegMapNetImpl(int descriptor_size, int classes);

  // Pre-batch-norm descriptor (the one used at run time), N x D.
  torch::Tensor encode(const torch::Tensor& grids, const torch::Tensor& scales);
  // What bn_dense1 normalises: relu(dense1(conv features, scales)), N x 512.
  torch::Tensor features(const torch::Tensor& grids, const torch::Tensor& scales);
  // Class logits from a descriptor (bn_descriptor -> dropout -> classes).
  torch::Tensor classify(const torch::Tensor& descriptor);
  // Reconstruction logits (before the sigmoid), N x X*Y*Z.
  torch::Tensor decode_logits(const torch::Tensor& descriptor);

  int descriptor_size, classes;
  torch::nn::Conv3d conv1{nullptr}, conv2{nullptr}, conv3{nullptr};
  torch::nn::Linear dense1{nullptr}, descriptor{nullptr};
  torch::nn::BatchNorm1d bn_dense1{nullptr}, bn_descriptor{nullptr};
  torch::nn::Dropout dropout_dense1{nullptr}, dropout_descriptor{nullptr};
  torch::nn::Linear class_logits{nullptr};
  torch::nn::Linear dec_dense{nullptr};
  torch::nn::ConvTranspose3d deconv1{nullptr}, deconv2{nullptr}, deconv3{nullptr};
};
TORCH_MODULE(SegMapNet);

// The semantics head on the frozen descriptor (reference §7.4).
struct SemanticsNetImpl : torch::nn::Module {
  explicit SemanticsNetImpl(int descriptor_size);
  torch::Tensor forward(const torch::Tensor& descriptor);
  torch::nn::Linear sem1{nullptr}, sem2{nullptr};
  torch::nn::Dropout dropout{nullptr};
};
TORCH_MODULE(SemanticsNet);

// The decoder's transposed convolutions, computed with plain convolutions
// (libtorch's own are slow on the CPU); w in ConvTranspose3d's layout
// (in, out, 3, 3, 3). A grid can be kept as its 8 parities: index
// 4 px + 2 py + pz holds the fine voxels (2i + px, 2j + py, 2k + pz).
using Parities = std::array<torch::Tensor, 8>;
// Stride 2, the output cropped to twice the input (TensorFlow's SAME: the
// first 2n of the 2n + 1 outputs per axis), as parities or interleaved.
Parities transposed_conv_stride2_parities(const torch::Tensor& x, const torch::Tensor& w);
torch::Tensor transposed_conv_stride2(const torch::Tensor& x, const torch::Tensor& w);
torch::Tensor interleave(const Parities& parities);
// Stride 1, padding 1, to one output channel (w: C x 1 x 3 x 3 x 3), on a
// grid given as parities; the output interleaved (N x 1 x 2X x 2Y x 2Z).
torch::Tensor transposed_conv_to_one(const Parities& x, const torch::Tensor& w);

// L_r of the reference: -mean(g t log o + (1 - g)(1 - t) log(1 - o)), written
// on logits (log o = -softplus(-z)) so that it cannot overflow.
torch::Tensor weighted_bce(const torch::Tensor& logits, const torch::Tensor& target, double gamma);

}  // namespace segmap::train
