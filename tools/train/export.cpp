#include "tools/train/export.hpp"

namespace segmap::train {
namespace {

std::vector<float> values(const torch::Tensor& t) {
  auto c = t.detach().to(torch::kCPU, torch::kFloat32).contiguous();
  return {c.data_ptr<float>(), c.data_ptr<float>() + c.numel()};
}

// torch Linear weight [out][in] -> kernels [in][out].
kernels::DenseLayer dense(const torch::Tensor& w, const torch::Tensor& b) {
  kernels::DenseLayer l;
  l.out = static_cast<int>(w.size(0));
  l.in = static_cast<int>(w.size(1));
  l.w = values(w.t());
  l.b = values(b);
  return l;
}

// Conv3d weight [cout][cin][kx][ky][kz] -> [kx][ky][kz][cin][cout];
// ConvTranspose3d weight [cin][cout][kx][ky][kz] -> the same target layout.
kernels::ConvLayer conv(const torch::Tensor& w, const torch::Tensor& b, bool transposed) {
  kernels::ConvLayer l;
  l.cout = static_cast<int>(transposed ? w.size(1) : w.size(0));
  l.cin = static_cast<int>(transposed ? w.size(0) : w.size(1));
  l.w = values(transposed ? w.permute({2, 3, 4, 0, 1}) : w.permute({2, 3, 4, 1, 0}));
  if (b.defined()) l.b = values(b);
  return l;
}

}  // namespace

kernels::Model to_model(SegMapNetImpl& net, SemanticsNetImpl* semantics) {
  torch::NoGradGuard no_grad;
  kernels::Model m;
  m.descriptor_size = net.descriptor_size;
  m.conv1 = conv(net.conv1->weight, net.conv1->bias, false);
  m.conv2 = conv(net.conv2->weight, net.conv2->bias, false);
  m.conv3 = conv(net.conv3->weight, net.conv3->bias, false);
  m.dense1 = dense(net.dense1->weight, net.dense1->bias);
  // bn(h) = a * h + c with a = gamma / sqrt(var + eps), c = beta - a * mean;
  // W bn(h) + b = (W diag(a)) h + (W c + b).
  const auto& bn = net.bn_dense1;
  const auto a = bn->weight / torch::sqrt(bn->running_var + bn->options.eps());
  const auto c = bn->bias - a * bn->running_mean;
  const auto w = net.descriptor->weight;  // [D][512]
  m.dense2 = dense(w * a.unsqueeze(0), net.descriptor->bias + torch::mv(w, c));
  if (semantics != nullptr) {
    export_semantics(*semantics, &m);
  } else {
    m.sem1 = dense(torch::zeros({64, net.descriptor_size}), torch::zeros({64}));
    m.sem2 = dense(torch::zeros({3, 64}), torch::zeros({3}));
  }
  export_decoder(net, &m);
  return m;
}

void export_semantics(SemanticsNetImpl& semantics, kernels::Model* m) {
  torch::NoGradGuard no_grad;
  m->sem1 = dense(semantics.sem1->weight, semantics.sem1->bias);
  m->sem2 = dense(semantics.sem2->weight, semantics.sem2->bias);
}

void export_decoder(SegMapNetImpl& net, kernels::Model* m) {
  torch::NoGradGuard no_grad;
  m->dec_dense = dense(net.dec_dense->weight, net.dec_dense->bias);
  m->deconv1 = conv(net.deconv1->weight, {}, true);
  m->deconv2 = conv(net.deconv2->weight, {}, true);
  m->deconv3 = conv(net.deconv3->weight, {}, true);
}

namespace {

torch::Tensor tensor(const std::vector<float>& v, std::vector<int64_t> shape) {
  return torch::from_blob(const_cast<float*>(v.data()), shape, torch::kFloat32).clone();
}

// kernels [in][out] -> torch Linear [out][in].
void import_dense(const kernels::DenseLayer& l, torch::nn::Linear& t) {
  t->weight.copy_(tensor(l.w, {l.in, l.out}).t());
  t->bias.copy_(tensor(l.b, {l.out}));
}

// A layer fed the standardised descriptor (x - mean) / scale, made to take x:
// W' = W diag(1 / scale), b' = b - W (mean / scale).
void unfold_standardisation(const kernels::Model& m, torch::nn::Linear& t) {
  if (m.descriptor_mean.empty()) return;
  const auto mean = tensor(m.descriptor_mean, {m.descriptor_size});
  const auto scale = tensor(m.descriptor_scale, {m.descriptor_size});
  const auto w = t->weight.clone();
  t->weight.copy_(w / scale.unsqueeze(0));
  t->bias.copy_(t->bias - torch::mv(w, mean / scale));
}

}  // namespace

bool import_model(const kernels::Model& m, SegMapNetImpl* net, SemanticsNetImpl* semantics, std::string* error) {
  torch::NoGradGuard no_grad;
  const auto same = [&](const char* what, int64_t a, int64_t b) {
    if (a == b) return true;
    *error = std::string("the model's ") + what + " has " + std::to_string(a) + " values, the network's " + std::to_string(b);
    return false;
  };
  if (!same("descriptor", m.descriptor_size, net->descriptor_size) || !same("dense1", m.dense1.out, net->dense1->weight.size(0)) ||
      !same("dense1 input", m.dense1.in, net->dense1->weight.size(1)) || !same("conv1", m.conv1.cout, net->conv1->weight.size(0)) ||
      !same("conv2", m.conv2.cout, net->conv2->weight.size(0)) || !same("conv3", m.conv3.cout, net->conv3->weight.size(0)) ||
      !same("semantics layer", m.sem1.out, semantics->sem1->weight.size(0)))
    return false;
  // kernels [kx][ky][kz][cin][cout] -> Conv3d [cout][cin][kx][ky][kz]
  auto conv = [&](const kernels::ConvLayer& l, torch::nn::Conv3d& t) {
    t->weight.copy_(tensor(l.w, {3, 3, 3, l.cin, l.cout}).permute({4, 3, 0, 1, 2}));
    t->bias.copy_(tensor(l.b, {l.cout}));
  };
  conv(m.conv1, net->conv1);
  conv(m.conv2, net->conv2);
  conv(m.conv3, net->conv3);
  import_dense(m.dense1, net->dense1);
  import_dense(m.dense2, net->descriptor);
  // The identity: a = weight / sqrt(var + eps) = 1, c = bias - a * mean = 0.
  auto& bn = net->bn_dense1;
  bn->weight.fill_(1.0);
  bn->bias.zero_();
  bn->running_mean.zero_();
  bn->running_var.fill_(1.0 - bn->options.eps());
  import_decoder(m, net);
  unfold_standardisation(m, net->dec_dense);
  import_dense(m.sem1, semantics->sem1);
  import_dense(m.sem2, semantics->sem2);
  unfold_standardisation(m, semantics->sem1);
  return true;
}

void import_decoder(const kernels::Model& m, SegMapNetImpl* net) {
  torch::NoGradGuard no_grad;
  const auto& d = m.dec_dense;  // kernels [in][out] -> torch [out][in]
  net->dec_dense->weight.copy_(tensor(d.w, {d.in, d.out}).t());
  net->dec_dense->bias.copy_(tensor(d.b, {d.out}));
  // kernels [kx][ky][kz][cin][cout] -> ConvTranspose3d [cin][cout][kx][ky][kz]
  auto deconv = [&](const kernels::ConvLayer& l, torch::nn::ConvTranspose3d& t) {
    t->weight.copy_(tensor(l.w, {3, 3, 3, l.cin, l.cout}).permute({3, 4, 0, 1, 2}));
  };
  deconv(m.deconv1, net->deconv1);
  deconv(m.deconv2, net->deconv2);
  deconv(m.deconv3, net->deconv3);
}

}  // namespace segmap::train
