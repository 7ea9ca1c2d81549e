#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <stdexcept>

#include "paths.hpp"
#include "segmap/kernels/inference.hpp"

namespace segmap::kernels {

const char* isa_name(Isa isa) {
  switch (isa) {
    case Isa::kScalar: return "scalar";
    case Isa::kAvx2: return "avx2";
    case Isa::kAvx2Vnni: return "avx2vnni";
    case Isa::kAvx512: return "avx512";
  }
  return "?";
}

bool isa_supported(Isa isa, const CpuFeatures& cpu) {
  switch (isa) {
    case Isa::kScalar: return true;
    case Isa::kAvx2: return cpu.avx2 && cpu.fma;
    case Isa::kAvx2Vnni: return cpu.avx2 && cpu.fma && cpu.avx_vnni;
    case Isa::kAvx512: return cpu.avx2 && cpu.fma && cpu.avx512f && cpu.avx512bw && cpu.avx512vl && cpu.avx512_vnni;
  }
  return false;
}

std::vector<Isa> supported_isas() {
  const CpuFeatures cpu = detect_cpu_features();
  std::vector<Isa> out;
  for (Isa i : {Isa::kScalar, Isa::kAvx2, Isa::kAvx2Vnni, Isa::kAvx512})
    if (isa_supported(i, cpu)) out.push_back(i);
  return out;
}

bool select_isa(Isa* isa, std::string* error) {
  const CpuFeatures cpu = detect_cpu_features();
  const char* env = std::getenv("SEGMAP_ISA");
  if (env == nullptr || *env == '\0') {
    *isa = Isa::kScalar;
    for (Isa i : {Isa::kAvx2, Isa::kAvx2Vnni, Isa::kAvx512})
      if (isa_supported(i, cpu)) *isa = i;
    return true;
  }
  const std::string want = env;
  for (Isa i : {Isa::kScalar, Isa::kAvx2, Isa::kAvx2Vnni, Isa::kAvx512}) {
    if (want != isa_name(i)) continue;
    if (!isa_supported(i, cpu)) {
      *error = "SEGMAP_ISA=" + want + ": this CPU (" + cpu.brand + ") lacks it";
      return false;
    }
    *isa = i;
    return true;
  }
  *error = "SEGMAP_ISA=" + want + ": unknown (scalar, avx2, avx2vnni, avx512)";
  return false;
}

namespace {

const detail::PathKernels& kernels_for(Isa isa) {
  static const detail::PathKernels generic = detail::generic_kernels();
  static const detail::PathKernels avx2 = detail::avx2_kernels();
  static const detail::PathKernels vnni = detail::avx2vnni_kernels();
  static const detail::PathKernels avx512 = detail::avx512_kernels();
  switch (isa) {
    case Isa::kAvx2: return avx2;
    case Isa::kAvx2Vnni: return vnni;
    case Isa::kAvx512: return avx512;
    default: return generic;
  }
}

constexpr int kFlat = 16384 + 3;

}  // namespace

struct Workspace::Buffers {
  AlignedVector<int32_t> list2, mapd2, listd2, map3, list3, mapd3, listd3;
  AlignedVector<float> delta1, c2, delta2;
  AlignedVector<int32_t> index1, count1, index2, count2, acc2;
  std::vector<int32_t*> tap_out;
  std::vector<const uint8_t*> tap_in, row2;
  std::vector<uint32_t> reach2;
  AlignedVector<float> x, h;             // [batch][16387], [batch][512]
  AlignedVector<float> dh, dhp, dd1p, dd2p;  // decoder
  AlignedVector<uint8_t> qin1, qin2, qx, qd3;  // int8 inputs
  detail::EncoderScratch enc() {
    return {list2.data(), delta1.data(), index1.data(),
            count1.data(), mapd2.data(), listd2.data(), c2.data(), map3.data(), list3.data(), delta2.data(),
            index2.data(), count2.data(), mapd3.data(), listd3.data(), acc2.data(), tap_out.data(), tap_in.data(), reach2.data(), row2.data(), qd3.data(), qin1.data(), qin2.data()};
  }
};

Workspace::Workspace(const Network& net, int max_batch) : b_(std::make_unique<Buffers>()), max_batch_(std::max(1, max_batch)) {
  auto& b = *b_;
  b.list2.resize(2048); b.delta1.resize(2048 * 32);
  b.index1.resize(2048 * 32); b.count1.resize(2048); b.index2.resize(256 * 64); b.count2.resize(256);
  b.mapd2.assign(2048, -1); b.listd2.resize(2048); b.c2.resize(2048 * 64);
  b.map3.assign(256, -1); b.list3.resize(256); b.delta2.resize(256 * 64);
  b.mapd3.assign(256, -1); b.listd3.resize(256);
  b.x.resize(static_cast<size_t>(max_batch_) * kFlat);
  b.h.resize(static_cast<size_t>(max_batch_) * 512);
  b.dh.resize(8192);
  b.dhp.assign(9 * 9 * 5 * 32, 0.f);
  b.dd1p.assign(17 * 17 * 9 * 32, 0.f);
  b.dd2p.assign(34 * 34 * 18 * 32, 0.f);
  // int8 input maps hold the background between calls (kernels restore what they touch).
  // Both carry a zero border (padding): 18x18x10 and 10x10x6 cells.
  b.qin1.assign(18 * 18 * 10 * 32, 0);
  b.qin2.assign(10 * 10 * 6 * 64, 0);
  if (net.model().has_int8) {
    for (int x = 0; x < 16; ++x)
      for (int y = 0; y < 16; ++y)
        for (int z = 0; z < 8; ++z)
          std::memcpy(b.qin1.data() + (((x + 1) * 18 + y + 1) * 10 + z + 1) * 32, net.background().q_pool1.data(), 32);
    for (int x = 0; x < 8; ++x)
      for (int y = 0; y < 8; ++y)
        for (int z = 0; z < 4; ++z)
          std::memcpy(b.qin2.data() + (((x + 1) * 10 + y + 1) * 6 + z + 1) * 64,
                      net.background().q_pool2.data() + ((x * 8 + y) * 4 + z) * 64, 64);
    b.acc2.resize(2048 * 64);
    b.tap_out.resize(2048 + 1);
    b.tap_in.resize(2048 + 1);
    b.reach2.resize(2048);
    b.row2.resize(2048);
    b.qd3.resize(256 * 64);
    b.qx.resize(static_cast<size_t>(max_batch_) * 16384);
  }
}

Workspace::~Workspace() = default;

Network::Network(Model model) : model_(std::move(model)), background_(compute_background(model_)) {}

void Network::describe(Isa isa, Precision precision, const SegmentGrid* grids, int n, float* out, Workspace* ws) const {
  const auto& k = kernels_for(isa);
  auto& b = *ws->b_;
  const Background& bg = background_;
  const detail::EncoderWeights w{model_.conv1.w.data(), model_.conv1.b.data(), model_.conv2.w.data(),
                                 model_.conv3.w.data(), bg.conv1.data(), bg.conv2_pre.data(), bg.conv2.data(),
                                 bg.pool2.data(), bg.conv3_pre.data(), bg.conv3.data()};
  const detail::EncoderScratch s = b.enc();
  const bool int8 = precision == Precision::kInt8 && model_.has_int8;
  detail::Int8Weights q{};
  if (int8)
    q = {model_.q_conv2.packed.data(), model_.q_conv3.packed.data(), model_.q_dense1.packed.data(),
         model_.q_conv2.multiplier.data(), model_.q_conv3.multiplier.data(), model_.q_dense1.multiplier.data(),
         model_.conv2.b.data(), model_.conv3.b.data(), 1.f / model_.q_conv2.in_scale, 1.f / model_.q_conv3.in_scale,
         1.f / model_.q_dense1.in_scale, bg.q_pool1.data(), bg.q_pool2.data(), bg.q_conv2.data(), bg.q_conv3.data(), bg.q_conv2_acc.data(), bg.q_conv2_tap.data(),
         bg.q_conv3_acc.data(), bg.q_conv3_off.data(),
         model_.dense1.w.data(), model_.dense1.b.data()};
  for (int done = 0; done < n; done += ws->max_batch()) {
    const int m = std::min(ws->max_batch(), n - done);
    for (int i = 0; i < m; ++i) {
      float* x = b.x.data() + static_cast<size_t>(i) * kFlat;
      if (int8) k.encode_conv_int8(w, q, grids[done + i].occupancy.data(), s, x);
      else k.encode_conv(w, grids[done + i].occupancy.data(), s, x);
      std::memcpy(x + 16384, grids[done + i].scale.data(), 3 * sizeof(float));
    }
    if (int8) {
      k.dense1_int8(q, b.x.data(), m, kFlat, b.qx.data(), b.h.data(), 512);
    } else {
      const detail::DenseView d1{model_.dense1.w.data(), model_.dense1.b.data(), model_.dense1.in, model_.dense1.out};
      k.dense_batch(d1, b.x.data(), m, kFlat, b.h.data(), 512, true);
    }
    const detail::DenseView d2{model_.dense2.w.data(), model_.dense2.b.data(), model_.dense2.in, model_.dense2.out};
    k.dense_batch(d2, b.h.data(), m, 512, out + static_cast<size_t>(done) * model_.descriptor_size,
                  model_.descriptor_size, true);
    standardize(model_, out + static_cast<size_t>(done) * model_.descriptor_size, m);
  }
}

void Network::decode(Isa isa, const float* descriptors, int n, float* out, Workspace* ws) const {
  const auto& k = kernels_for(isa);
  auto& b = *ws->b_;
  const detail::DecoderWeights w{{model_.dec_dense.w.data(), model_.dec_dense.b.data(), model_.dec_dense.in,
                                  model_.dec_dense.out},
                                 model_.deconv1.w.data(), model_.deconv2.w.data(), model_.deconv3.w.data()};
  const detail::DecoderScratch s{b.dh.data(), b.dhp.data(), b.dd1p.data(), b.dd2p.data()};
  for (int i = 0; i < n; ++i)
    k.decode(w, descriptors + static_cast<size_t>(i) * model_.descriptor_size, s, out + static_cast<size_t>(i) * kGridVoxels);
}

void Network::classify(const float* descriptors, int n, float* logits) const {
  for (int i = 0; i < n; ++i)
    reference_classify(model_, descriptors + static_cast<size_t>(i) * model_.descriptor_size, logits + i * kSemanticClasses);
}

}  // namespace segmap::kernels
