#include "tools/train/net.hpp"

#include "segmap/kernels/network_input.hpp"

namespace segmap::train {
namespace {

namespace nn = torch::nn;
namespace F = torch::nn::functional;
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

// libtorch 1.13 runs transposed 3-D convolutions through its slow reference
// code on the CPU (no oneDNN path), and a one-channel output is slow on every
// path it has: the decoder cost more than the encoder in a training step. The
// two functions below compute the same layers (the module weights, in
// ConvTranspose3d's layout, are the parameters) with oneDNN convolutions and
// GEMMs; tests/test_train.cpp checks values and gradients against
// ConvTranspose3d.

torch::Tensor transposed_conv_stride2(const torch::Tensor& x, const torch::Tensor& w) {
  // Along an axis, input i with tap k reaches output 2i + k: an even output 2m
  // takes x[m] w[0] + x[m-1] w[2], an odd one x[m] w[1]. So each of the 8
  // output parities is a plain convolution (kernel 2 or 1 per axis) of the
  // input padded by one in front, and the parities interleave.
  const int64_t n = x.size(0), c_out = w.size(1), X = x.size(2), Y = x.size(3), Z = x.size(4);
  const auto padded = F::pad(x, F::PadFuncOptions({1, 0, 1, 0, 1, 0}));
  const auto w_conv = w.transpose(0, 1);  // out, in, k, k, k
  const auto even_taps = torch::tensor({2, 0}, torch::TensorOptions().dtype(torch::kLong).device(w.device()));
  std::vector<torch::Tensor> parities;
  for (int parity = 0; parity < 8; ++parity) {
    torch::Tensor in = padded, k = w_conv;
    const int64_t size[3] = {X, Y, Z};
    for (int axis = 0; axis < 3; ++axis) {
      if ((parity >> (2 - axis)) & 1) {
        in = in.narrow(2 + axis, 1, size[axis]);
        k = k.narrow(2 + axis, 1, 1);
      } else {
        k = k.index_select(2 + axis, even_taps);
      }
    }
    parities.push_back(F::conv3d(in, k.contiguous()));
  }
  // (px, py, pz, n, c, X, Y, Z) -> (n, c, X, px, Y, py, Z, pz)
  return torch::stack(parities)
      .view({2, 2, 2, n, c_out, X, Y, Z})
      .permute({3, 4, 5, 0, 6, 1, 7, 2})
      .reshape({n, c_out, 2 * X, 2 * Y, 2 * Z});
}

namespace {

// Along an axis of length len, tap k of a stride-1, padding-1 transposed
// convolution takes output o from input o + 1 - k: the range of o, the range
// of the input and their length.
struct TapRange {
  int64_t out, in, len;
};
TapRange tap_range(int k, int64_t len) { return {k == 2 ? 1 : 0, k == 0 ? 1 : 0, k == 1 ? len : len - 1}; }

torch::Tensor tap_view(const torch::Tensor& t, int tap, int64_t X, int64_t Y, int64_t Z, bool out_side) {
  const TapRange r[3] = {tap_range(tap / 9, X), tap_range(tap / 3 % 3, Y), tap_range(tap % 3, Z)};
  torch::Tensor v = t;
  for (int a = 0; a < 3; ++a) v = v.narrow(1 + a, out_side ? r[a].out : r[a].in, r[a].len);
  return v;
}

// 3x3x3, stride 1, padding 1, C channels to one: per sample, a GEMM gives the
// 27 tap maps (tap x channel weights times the channels), and the output sums
// them shifted. The backward pass is the same two steps the other way round.
struct TransposedConvToOne : torch::autograd::Function<TransposedConvToOne> {
  static torch::Tensor forward(torch::autograd::AutogradContext* ctx, const torch::Tensor& x, const torch::Tensor& w) {
    ctx->save_for_backward({x, w});
    const int64_t n = x.size(0), c = x.size(1), X = x.size(2), Y = x.size(3), Z = x.size(4);
    const auto taps = w.reshape({c, 27}).t().unsqueeze(0).expand({n, 27, c});
    const auto maps = torch::bmm(taps, x.reshape({n, c, X * Y * Z})).view({n, 27, X, Y, Z});
    auto out = torch::zeros({n, X, Y, Z}, x.options());
    for (int t = 0; t < 27; ++t) tap_view(out, t, X, Y, Z, true).add_(tap_view(maps.select(1, t), t, X, Y, Z, false));
    return out.unsqueeze(1);
  }
  static torch::autograd::variable_list backward(torch::autograd::AutogradContext* ctx, torch::autograd::variable_list grad) {
    const auto saved = ctx->get_saved_variables();
    const auto &x = saved[0], &w = saved[1];
    const int64_t n = x.size(0), c = x.size(1), X = x.size(2), Y = x.size(3), Z = x.size(4);
    const auto g = grad[0].select(1, 0);
    auto grad_maps = torch::zeros({n, 27, X, Y, Z}, x.options());
    for (int t = 0; t < 27; ++t) tap_view(grad_maps.select(1, t), t, X, Y, Z, false).copy_(tap_view(g, t, X, Y, Z, true));
    const auto gm = grad_maps.view({n, 27, X * Y * Z});
    const auto grad_x = torch::bmm(w.reshape({c, 27}).unsqueeze(0).expand({n, c, 27}), gm).view(x.sizes());
    const auto grad_w = torch::bmm(x.reshape({n, c, X * Y * Z}), gm.transpose(1, 2)).sum(0).view(w.sizes());
    return {grad_x, grad_w};
  }
};

}  // namespace

torch::Tensor transposed_conv_to_one(const torch::Tensor& x, const torch::Tensor& w) {
  return TransposedConvToOne::apply(x.contiguous(), w);
}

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
  x = torch::relu(transposed_conv_stride2(x, deconv1->weight));
  x = torch::relu(transposed_conv_stride2(x, deconv2->weight));
  return transposed_conv_to_one(x, deconv3->weight).reshape({n, kGridX * kGridY * kGridZ});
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
  const auto log_o = -F::softplus(-z);
  const auto log_1mo = -F::softplus(z);
  return -(gamma * t * log_o + (1.0 - gamma) * (1.0 - t) * log_1mo).mean();
}

}  // namespace segmap::train
