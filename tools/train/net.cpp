#include "tools/train/net.hpp"

#include "segmap/kernels/network_input.hpp"

namespace segmap::train {
namespace {

namespace nn = torch::nn;
using kernels::kGridX;
using kernels::kGridY;
using kernels::kGridZ;

template <typename Layer>
void xavier(Layer& l) {
  nn::init::xavier_uniform_(l->weight);
  if (l->options.bias()) nn::init::zeros_(l->bias);
}

// Batch norm as the reference's framework default: moving average 0.99
// (torch counts the other way), epsilon 1e-3.
nn::BatchNorm1dOptions bn(int n) { return nn::BatchNorm1dOptions(n).momentum(0.01).eps(1e-3); }

}  // namespace

SegMapNetImpl::SegMapNetImpl(int d, int n_classes) : descriptor_size(d), classes(n_classes) {
  conv1 = register_module("conv1", nn::Conv3d(nn::Conv3dOptions(1, 32, 3).padding(1)));
  conv2 = register_module("conv2", nn::Conv3d(nn::Conv3dOptions(32, 64, 3).padding(1)));
  conv3 = register_module("conv3", nn::Conv3d(nn::Conv3dOptions(64, 64, 3).padding(1)));
  dense1 = register_module("dense1", nn::Linear(16384 + 3, 512));
  bn_dense1 = register_module("bn_dense1", nn::BatchNorm1d(bn(512)));
  dropout_dense1 = register_module("dropout_dense1", nn::Dropout(0.5));
  descriptor = register_module("descriptor", nn::Linear(512, d));
  if (classes > 0) {
    bn_descriptor = register_module("bn_descriptor", nn::BatchNorm1d(bn(d)));
    dropout_descriptor = register_module("dropout_descriptor", nn::Dropout(0.35));
    class_logits = register_module("classes", nn::Linear(d, classes));
    xavier(class_logits);
  }
  dec_dense = register_module("dec_dense", nn::Linear(d, 8192));
  // Stride 2, no padding: input i reaches outputs 2i + k; the last output row
  // is cropped (TensorFlow's SAME for a transposed convolution).
  deconv1 = register_module("deconv1", nn::ConvTranspose3d(nn::ConvTranspose3dOptions(32, 32, 3).stride(2).bias(false)));
  deconv2 = register_module("deconv2", nn::ConvTranspose3d(nn::ConvTranspose3dOptions(32, 32, 3).stride(2).bias(false)));
  deconv3 = register_module("deconv3", nn::ConvTranspose3d(nn::ConvTranspose3dOptions(32, 1, 3).padding(1).bias(false)));
  xavier(conv1); xavier(conv2); xavier(conv3); xavier(dense1); xavier(descriptor); xavier(dec_dense);
  xavier(deconv1); xavier(deconv2); xavier(deconv3);
}

torch::Tensor SegMapNetImpl::encode(const torch::Tensor& grids, const torch::Tensor& scales) {
  namespace F = torch::nn::functional;
  auto x = F::max_pool3d(torch::relu(conv1(grids)), F::MaxPool3dFuncOptions(2));
  x = F::max_pool3d(torch::relu(conv2(x)), F::MaxPool3dFuncOptions(2));
  x = torch::relu(conv3(x));
  x = x.permute({0, 2, 3, 4, 1}).reshape({x.size(0), 16384});
  x = torch::cat({x, scales}, 1);
  x = dropout_dense1(bn_dense1(torch::relu(dense1(x))));
  return torch::relu(descriptor(x));
}

torch::Tensor SegMapNetImpl::classify(const torch::Tensor& d) {
  return class_logits(dropout_descriptor(bn_descriptor(d)));
}

torch::Tensor SegMapNetImpl::decode_logits(const torch::Tensor& d) {
  const int64_t n = d.size(0);
  auto x = torch::relu(dec_dense(d)).view({n, 8, 8, 4, 32}).permute({0, 4, 1, 2, 3});
  using torch::indexing::Slice;
  x = torch::relu(deconv1(x)).index({Slice(), Slice(), Slice(0, 16), Slice(0, 16), Slice(0, 8)});
  x = torch::relu(deconv2(x)).index({Slice(), Slice(), Slice(0, kGridX), Slice(0, kGridY), Slice(0, kGridZ)});
  return deconv3(x).reshape({n, kGridX * kGridY * kGridZ});
}

SemanticsNetImpl::SemanticsNetImpl(int d) {
  sem1 = register_module("sem1", nn::Linear(d, 64));
  dropout = register_module("dropout", nn::Dropout(0.5));
  sem2 = register_module("sem2", nn::Linear(64, 3));
  xavier(sem1);
  xavier(sem2);
}

torch::Tensor SemanticsNetImpl::forward(const torch::Tensor& d) { return sem2(dropout(torch::relu(sem1(d)))); }

torch::Tensor weighted_bce(const torch::Tensor& z, const torch::Tensor& t, double gamma) {
  namespace F = torch::nn::functional;
  const auto log_o = -F::softplus(-z);
  const auto log_1mo = -F::softplus(z);
  return -(gamma * t * log_o + (1.0 - gamma) * (1.0 - t) * log_1mo).mean();
}

}  // namespace segmap::train
