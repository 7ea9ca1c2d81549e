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
// functions below compute the same layers (the module weights, in
// ConvTranspose3d's layout, are the parameters) with oneDNN convolutions;
// tests/test_train.cpp checks values and gradients against ConvTranspose3d.

Parities transposed_conv_stride2_parities(const torch::Tensor& x, const torch::Tensor& w) {
  // Along an axis, input i with tap k reaches output 2i + k: an even output 2m
  // takes x[m] w[0] + x[m-1] w[2], an odd one x[m] w[1]. So each of the 8
  // output parities is a plain convolution (kernel 2 or 1 per axis) of the
  // input padded by one in front.
  const int64_t size[3] = {x.size(2), x.size(3), x.size(4)};
  const auto padded = F::pad(x, F::PadFuncOptions({1, 0, 1, 0, 1, 0}));
  const auto w_conv = w.transpose(0, 1);  // out, in, k, k, k
  const auto even_taps = torch::tensor({2, 0}, torch::TensorOptions().dtype(torch::kLong).device(w.device()));
  Parities out;
  for (int parity = 0; parity < 8; ++parity) {
    torch::Tensor in = padded, k = w_conv;
    for (int axis = 0; axis < 3; ++axis) {
      if ((parity >> (2 - axis)) & 1) {
        in = in.narrow(2 + axis, 1, size[axis]);
        k = k.narrow(2 + axis, 1, 1);
      } else {
        k = k.index_select(2 + axis, even_taps);
      }
    }
    out[parity] = F::conv3d(in, k.contiguous());
  }
  return out;
}

torch::Tensor interleave(const Parities& p) {
  const int64_t n = p[0].size(0), c = p[0].size(1), X = p[0].size(2), Y = p[0].size(3), Z = p[0].size(4);
  // (px, py, pz, n, c, X, Y, Z) -> (n, c, X, px, Y, py, Z, pz)
  return torch::stack(p)
      .view({2, 2, 2, n, c, X, Y, Z})
      .permute({3, 4, 5, 0, 6, 1, 7, 2})
      .reshape({n, c, 2 * X, 2 * Y, 2 * Z});
}

torch::Tensor transposed_conv_stride2(const torch::Tensor& x, const torch::Tensor& w) {
  return interleave(transposed_conv_stride2_parities(x, w));
}

namespace {

// A stride-1, padding-1 transposed convolution takes output o from input
// o + 1 - k through tap k. On the parities of a grid (fine index 2m + p), the
// output parity p with tap k reads input parity q at coarse m + s, where
// p + 1 - k = 2s + q.
struct TapShift {
  int parity;     // of the input, 0..7
  int shift[3];   // coarse, -1..1 per axis
};
TapShift tap_shift(int out_parity, int tap) {
  TapShift t{0, {0, 0, 0}};
  for (int a = 0; a < 3; ++a) {
    const int p = (out_parity >> (2 - a)) & 1, k = a == 0 ? tap / 9 : a == 1 ? tap / 3 % 3 : tap % 3;
    const int d = p + 1 - k, q = d & 1;
    t.parity |= q << (2 - a);
    t.shift[a] = (d - q) / 2;
  }
  return t;
}

// The part of a coarse grid (axes 1..3 of t) that a shift reads (in) or
// writes (out): output m takes input m + shift where both lie in the grid.
torch::Tensor shifted(const torch::Tensor& t, const TapShift& s, bool in) {
  torch::Tensor v = t;
  for (int a = 0; a < 3; ++a) {
    const int64_t len = t.size(1 + a), sh = s.shift[a];
    const int64_t start = sh == 0 ? 0 : (sh > 0) == in ? 1 : 0;
    v = v.narrow(1 + a, start, len - (sh == 0 ? 0 : 1));
  }
  return v;
}

// Output parity p of a fine n x 2X x 2Y x 2Z grid: a strided view.
torch::Tensor parity_view(const torch::Tensor& fine, int p) {
  using torch::indexing::None;
  using torch::indexing::Slice;
  return fine.index({Slice(), Slice((p >> 2) & 1, None, 2), Slice((p >> 1) & 1, None, 2), Slice(p & 1, None, 2)});
}

// The sum over taps of a stride-1, padding-1 transposed convolution: the
// output (one channel, fine grid) from the 27 tap maps of each input parity
// (n x 27 x X x Y x Z: the channels already weighted per tap). Through
// autograd, 216 shifted views would each zero-fill a gradient of a whole map;
// here the backward pass copies each map's part once.
struct TapSum : torch::autograd::Function<TapSum> {
  static torch::Tensor forward(torch::autograd::AutogradContext*, const torch::Tensor& m0, const torch::Tensor& m1,
                               const torch::Tensor& m2, const torch::Tensor& m3, const torch::Tensor& m4,
                               const torch::Tensor& m5, const torch::Tensor& m6, const torch::Tensor& m7) {
    const std::array<torch::Tensor, 8> maps = {m0, m1, m2, m3, m4, m5, m6, m7};
    const int64_t n = m0.size(0), X = m0.size(2), Y = m0.size(3), Z = m0.size(4);
    auto out = torch::zeros({n, 2 * X, 2 * Y, 2 * Z}, m0.options());
    for (int p = 0; p < 8; ++p) {
      const auto out_p = parity_view(out, p);
      for (int t = 0; t < 27; ++t) {
        const TapShift s = tap_shift(p, t);
        shifted(out_p, s, false).add_(shifted(maps[s.parity].select(1, t), s, true));
      }
    }
    return out.unsqueeze(1);
  }
  static torch::autograd::variable_list backward(torch::autograd::AutogradContext*, torch::autograd::variable_list grad) {
    const auto g = grad[0].select(1, 0);  // n x 2X x 2Y x 2Z: the maps' sizes follow
    torch::autograd::variable_list grad_maps(8);
    for (auto& m : grad_maps) m = torch::zeros({g.size(0), 27, g.size(1) / 2, g.size(2) / 2, g.size(3) / 2}, g.options());
    // Each (input parity, tap) is read by exactly one output parity: copies.
    for (int p = 0; p < 8; ++p) {
      const auto g_p = parity_view(g, p);
      for (int t = 0; t < 27; ++t) {
        const TapShift s = tap_shift(p, t);
        shifted(grad_maps[s.parity].select(1, t), s, true).copy_(shifted(g_p, s, false));
      }
    }
    return grad_maps;
  }
};

}  // namespace

// 3x3x3, stride 1, padding 1, C channels to one, on a grid given as its 8
// parities (the stride-2 layer's outputs, never interleaved: that copy cost
// more than the layer): per parity a 1x1x1 convolution to 27 channels gives
// the tap maps (oneDNN, batched over the samples: per-sample GEMMs were slow),
// and the output sums them shifted.
torch::Tensor transposed_conv_to_one(const Parities& x, const torch::Tensor& w) {
  const int64_t c = w.size(0);
  const auto taps = w.reshape({c, 27}).t().reshape({27, c, 1, 1, 1});
  std::array<torch::Tensor, 8> maps;
  for (int q = 0; q < 8; ++q) maps[q] = F::conv3d(x[q], taps);
  return TapSum::apply(maps[0], maps[1], maps[2], maps[3], maps[4], maps[5], maps[6], maps[7]);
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

torch::Tensor SegMapNetImpl::features(const torch::Tensor& grids, const torch::Tensor& scales) {
  // relu(max) = max(relu), and the gradients are the same: pooling first
  // leaves the rectifier an eighth of the values.
  auto x = torch::relu(F::max_pool3d(conv1(grids), F::MaxPool3dFuncOptions(2)));
  x = torch::relu(F::max_pool3d(conv2(x), F::MaxPool3dFuncOptions(2)));
  x = torch::relu(conv3(x));
  x = x.permute({0, 2, 3, 4, 1}).reshape({x.size(0), 16384});
  x = torch::cat({x, scales}, 1);
  return torch::relu(dense1(x));
}

torch::Tensor SegMapNetImpl::encode(const torch::Tensor& grids, const torch::Tensor& scales) {
  return torch::relu(descriptor(dropout_dense1(bn_dense1(features(grids, scales)))));
}

torch::Tensor SegMapNetImpl::classify(const torch::Tensor& d) {
  return class_logits(dropout_descriptor(bn_descriptor(d)));
}

torch::Tensor SegMapNetImpl::decode_logits(const torch::Tensor& d) {
  const int64_t n = d.size(0);
  auto x = torch::relu(dec_dense(d)).view({n, 8, 8, 4, 32}).permute({0, 4, 1, 2, 3});
  x = torch::relu(transposed_conv_stride2(x, deconv1->weight));
  Parities fine = transposed_conv_stride2_parities(x, deconv2->weight);
  for (auto& p : fine) p = torch::relu(p);
  return transposed_conv_to_one(fine, deconv3->weight).reshape({n, kGridX * kGridY * kGridZ});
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
