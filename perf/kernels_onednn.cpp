// oneDNN on the same encoder and decoder, one thread: the anchor the kernels
// are measured against (a benchmark dependency only, never in the product). Random weights;
// dense1 reads conv3's 16384 outputs (the 3 scale inputs are left out: 0.02 %
// of its MACs). Cap the ISA with DNNL_MAX_CPU_ISA=AVX2 (perf/run-kernels does
// both runs); pin one thread with OMP_NUM_THREADS=1.
#include <benchmark/benchmark.h>

#include <map>
#include <memory>
#include <random>

#include "oneapi/dnnl/dnnl.hpp"

using namespace dnnl;
using tag = memory::format_tag;
using dt = memory::data_type;

namespace {

constexpr double kEncoderMacs = 32.0 * 32 * 16 * 27 * 32 + 16.0 * 16 * 8 * 27 * 32 * 64 +
                                8.0 * 8 * 4 * 27 * 64 * 64 + 16387.0 * 512 + 512.0 * 64;
constexpr double kDecoderMacs = 64.0 * 8192 + 8.0 * 8 * 4 * 27 * 32 * 32 + 16.0 * 16 * 8 * 27 * 32 * 32 +
                                32.0 * 32 * 16 * 27 * 32;

struct Net {
  engine eng{engine::kind::cpu, 0};
  stream strm{eng};
  std::vector<std::pair<primitive, std::unordered_map<int, memory>>> steps;
  memory input;
};

memory random_memory(const memory::desc& md, const engine& eng, std::mt19937& rng, float lo, float hi) {
  memory m(md, eng);
  const size_t n = md.get_size() / memory::data_type_size(md.data_type());
  if (md.data_type() == dt::f32) {
    std::uniform_real_distribution<float> u(lo, hi);
    auto* p = static_cast<float*>(m.get_data_handle());
    for (size_t i = 0; i < n; ++i) p[i] = u(rng);
  } else {
    std::uniform_int_distribution<int> u(static_cast<int>(lo), static_cast<int>(hi));
    auto* p = static_cast<int8_t*>(m.get_data_handle());
    for (size_t i = 0; i < n; ++i) p[i] = static_cast<int8_t>(u(rng));
  }
  return m;
}

// Adds a convolution (3x3x3, same, ReLU) and returns its output memory.
memory conv(Net& net, memory src, int cout, bool int8, std::mt19937& rng) {
  const auto sd = src.get_desc();
  const memory::dims d = sd.dims();
  const memory::dims out = {d[0], cout, d[2], d[3], d[4]};
  const memory::desc src_md(d, int8 ? dt::u8 : dt::f32, tag::any);
  const memory::desc w_md({cout, d[1], 3, 3, 3}, int8 ? dt::s8 : dt::f32, tag::any);
  const memory::desc b_md({cout}, dt::f32, tag::x);
  const memory::desc dst_md(out, int8 ? dt::u8 : dt::f32, tag::any);
  convolution_forward::desc cd(prop_kind::forward_inference, algorithm::convolution_direct, src_md, w_md, b_md, dst_md,
                               {1, 1, 1}, {1, 1, 1}, {1, 1, 1});
  primitive_attr attr;
  post_ops ops;
  ops.append_eltwise(1.f, algorithm::eltwise_relu, 0.f, 0.f);
  attr.set_post_ops(ops);
  if (int8) attr.set_output_scales(0, {0.01f});
  convolution_forward::primitive_desc pd(cd, attr, net.eng);
  memory s = src;
  if (pd.src_desc() != sd) {
    s = memory(pd.src_desc(), net.eng);
    net.steps.push_back({reorder(src, s), {{DNNL_ARG_FROM, src}, {DNNL_ARG_TO, s}}});
  }
  const memory w = random_memory(pd.weights_desc(), net.eng, rng, int8 ? -127.f : -0.05f, int8 ? 127.f : 0.05f);
  const memory b = random_memory(b_md, net.eng, rng, -0.05f, 0.15f);
  memory dst(pd.dst_desc(), net.eng);
  net.steps.push_back({convolution_forward(pd), {{DNNL_ARG_SRC, s}, {DNNL_ARG_WEIGHTS, w}, {DNNL_ARG_BIAS, b}, {DNNL_ARG_DST, dst}}});
  return dst;
}

memory pool(Net& net, memory src) {
  const auto sd = src.get_desc();
  const memory::dims d = sd.dims();
  const memory::desc dst_md({d[0], d[1], d[2] / 2, d[3] / 2, d[4] / 2}, sd.data_type(), tag::any);
  pooling_forward::desc pdsc(prop_kind::forward_inference, algorithm::pooling_max, sd, dst_md, {2, 2, 2}, {2, 2, 2},
                             {0, 0, 0}, {0, 0, 0});
  pooling_forward::primitive_desc pd(pdsc, net.eng);
  memory dst(pd.dst_desc(), net.eng);
  net.steps.push_back({pooling_forward(pd), {{DNNL_ARG_SRC, src}, {DNNL_ARG_DST, dst}}});
  return dst;
}

memory dense(Net& net, memory src, int out, bool int8_src, std::mt19937& rng) {
  const auto sd = src.get_desc();
  memory::dims wd = sd.dims();
  wd[0] = out;
  const memory::desc src_md(sd.dims(), sd.data_type(), tag::any);
  const memory::desc w_md(wd, int8_src ? dt::s8 : dt::f32, tag::any);
  const memory::desc b_md({out}, dt::f32, tag::x);
  const memory::desc dst_md({sd.dims()[0], out}, dt::f32, tag::any);
  inner_product_forward::desc id(prop_kind::forward_inference, src_md, w_md, b_md, dst_md);
  primitive_attr attr;
  post_ops ops;
  ops.append_eltwise(1.f, algorithm::eltwise_relu, 0.f, 0.f);
  attr.set_post_ops(ops);
  if (int8_src) attr.set_output_scales(0, {0.01f});
  inner_product_forward::primitive_desc pd(id, attr, net.eng);
  memory s = src;
  if (pd.src_desc() != sd) {
    s = memory(pd.src_desc(), net.eng);
    net.steps.push_back({reorder(src, s), {{DNNL_ARG_FROM, src}, {DNNL_ARG_TO, s}}});
  }
  const memory w = random_memory(pd.weights_desc(), net.eng, rng, int8_src ? -127.f : -0.01f, int8_src ? 127.f : 0.01f);
  const memory b = random_memory(b_md, net.eng, rng, -0.05f, 0.15f);
  memory dst(pd.dst_desc(), net.eng);
  net.steps.push_back({inner_product_forward(pd), {{DNNL_ARG_SRC, s}, {DNNL_ARG_WEIGHTS, w}, {DNNL_ARG_BIAS, b}, {DNNL_ARG_DST, dst}}});
  return dst;
}

// Adds a transposed convolution (3x3x3) and its activation. Our decoder
// keeps outputs 0 .. 2n - 1 of a stride-2 one (o = 2i + k): oneDNN's right
// padding of 1 crops the last, as the reference does.
memory deconv(Net& net, memory src, int cout, int stride, int pad_l, int pad_r, algorithm act, std::mt19937& rng) {
  const auto sd = src.get_desc();
  const memory::dims d = sd.dims();
  memory::dims out = {d[0], cout, 0, 0, 0};
  for (int i = 2; i < 5; ++i) out[i] = (d[i] - 1) * stride - pad_l - pad_r + 3;
  const memory::desc src_md(d, dt::f32, tag::any);
  const memory::desc w_md({cout, d[1], 3, 3, 3}, dt::f32, tag::any);
  const memory::desc b_md({cout}, dt::f32, tag::x);
  const memory::desc dst_md(out, dt::f32, tag::any);
  deconvolution_forward::desc dd(prop_kind::forward_inference, algorithm::deconvolution_direct, src_md, w_md, b_md,
                                 dst_md, {stride, stride, stride}, {pad_l, pad_l, pad_l}, {pad_r, pad_r, pad_r});
  // The activation as its own primitive: fused, oneDNN 2.6 falls back to code
  // ~10x slower (../shared/docs/performance-notes.md).
  deconvolution_forward::primitive_desc pd(dd, net.eng);
  memory s = src;
  if (pd.src_desc() != sd) {
    s = memory(pd.src_desc(), net.eng);
    net.steps.push_back({reorder(src, s), {{DNNL_ARG_FROM, src}, {DNNL_ARG_TO, s}}});
  }
  const memory w = random_memory(pd.weights_desc(), net.eng, rng, -0.05f, 0.05f);
  const memory b = random_memory(b_md, net.eng, rng, -0.05f, 0.15f);
  memory dst(pd.dst_desc(), net.eng);
  net.steps.push_back({deconvolution_forward(pd), {{DNNL_ARG_SRC, s}, {DNNL_ARG_WEIGHTS, w}, {DNNL_ARG_BIAS, b}, {DNNL_ARG_DST, dst}}});
  eltwise_forward::primitive_desc ed(eltwise_forward::desc(prop_kind::forward_inference, act, pd.dst_desc(), 0.f, 0.f),
                                     net.eng);
  net.steps.push_back({eltwise_forward(ed), {{DNNL_ARG_SRC, dst}, {DNNL_ARG_DST, dst}}});
  return dst;
}

// The decoder: dense 64 -> 8192 + ReLU, seen as 32 x 8x8x4, then the three
// transposed convolutions (the last with the sigmoid), batch 1.
std::unique_ptr<Net> build_decoder() {
  auto net = std::make_unique<Net>();
  std::mt19937 rng(4);
  net->input = random_memory(memory::desc({1, 64}, dt::f32, tag::nc), net->eng, rng, 0.f, 1.f);
  memory h = dense(*net, net->input, 8192, false, rng);
  memory hp(memory::desc({1, 32, 8, 8, 4}, dt::f32, tag::ndhwc), net->eng, h.get_data_handle());
  memory x = deconv(*net, hp, 32, 2, 0, 1, algorithm::eltwise_relu, rng);
  x = deconv(*net, x, 32, 2, 0, 1, algorithm::eltwise_relu, rng);
  deconv(*net, x, 1, 1, 1, 1, algorithm::eltwise_logistic, rng);
  return net;
}

std::unique_ptr<Net> build(int batch, bool int8) {
  auto net = std::make_unique<Net>();
  std::mt19937 rng(3);
  // Logical dims N, C, D, H, W = our x, y, z; a binary input ~3 % occupied.
  const memory::desc in_md({batch, 1, 32, 32, 16}, int8 ? dt::u8 : dt::f32, tag::ndhwc);
  net->input = memory(in_md, net->eng);
  std::bernoulli_distribution occ(0.03);
  const size_t n = static_cast<size_t>(batch) * 16384;
  if (int8) {
    auto* p = static_cast<uint8_t*>(net->input.get_data_handle());
    for (size_t i = 0; i < n; ++i) p[i] = occ(rng) ? 100 : 0;
  } else {
    auto* p = static_cast<float*>(net->input.get_data_handle());
    for (size_t i = 0; i < n; ++i) p[i] = occ(rng) ? 1.f : 0.f;
  }
  memory x = conv(*net, net->input, 32, int8, rng);
  x = pool(*net, x);
  x = conv(*net, x, 64, int8, rng);
  x = pool(*net, x);
  x = conv(*net, x, 64, int8, rng);
  x = dense(*net, x, 512, int8, rng);
  dense(*net, x, 64, false, rng);
  return net;
}

void BM_OneDnnEncoder(benchmark::State& state) {
  const int batch = static_cast<int>(state.range(0));
  const bool int8 = state.range(1) != 0;
  static std::map<std::pair<int, bool>, std::unique_ptr<Net>> nets;
  auto& net = nets[{batch, int8}];
  if (!net) net = build(batch, int8);
  for (auto _ : state) {
    for (auto& [p, args] : net->steps) p.execute(net->strm, args);
    net->strm.wait();
  }
  state.counters["dense_MACs_per_segment"] = kEncoderMacs;
  state.counters["segments"] = benchmark::Counter(batch * static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
  state.SetLabel(std::string("onednn ") + (int8 ? "int8" : "fp32"));
}

void BM_OneDnnDecoder(benchmark::State& state) {
  static std::unique_ptr<Net> net = build_decoder();
  for (auto _ : state) {
    for (auto& [p, args] : net->steps) p.execute(net->strm, args);
    net->strm.wait();
  }
  state.counters["dense_MACs_per_segment"] = kDecoderMacs;
  state.SetLabel("onednn fp32");
}

}  // namespace

BENCHMARK(BM_OneDnnDecoder)->Unit(benchmark::kMillisecond)->MinTime(0.5);
BENCHMARK(BM_OneDnnEncoder)->ArgsProduct({{1, 32}, {0, 1}})->ArgNames({"batch", "int8"})->Unit(benchmark::kMillisecond)->MinTime(0.5);
BENCHMARK_MAIN();
