// The network as plain dense loops: slow and obviously right. Tests compare
// every optimised path against these.
#include <cmath>
#include <cstring>

#include "quant.hpp"
#include "segmap/kernels/inference.hpp"

namespace segmap::kernels {
namespace {

struct Dims {
  int x, y, z;
  int count() const { return x * y * z; }
  int at(int i, int j, int k) const { return (i * y + j) * z + k; }
};

// out[v] = b + sum_d in[v + d] W[d + 1], zero padding ("same").
void conv_same(const std::vector<float>& in, Dims g, int cin, const ConvLayer& l, bool relu, std::vector<float>* out) {
  out->assign(static_cast<size_t>(g.count()) * l.cout, 0.f);
  for (int x = 0; x < g.x; ++x)
    for (int y = 0; y < g.y; ++y)
      for (int z = 0; z < g.z; ++z) {
        float* o = out->data() + static_cast<size_t>(g.at(x, y, z)) * l.cout;
        for (int co = 0; co < l.cout; ++co) o[co] = l.b.empty() ? 0.f : l.b[co];
        for (int kx = 0; kx < 3; ++kx)
          for (int ky = 0; ky < 3; ++ky)
            for (int kz = 0; kz < 3; ++kz) {
              const int ix = x + kx - 1, iy = y + ky - 1, iz = z + kz - 1;
              if (ix < 0 || iy < 0 || iz < 0 || ix >= g.x || iy >= g.y || iz >= g.z) continue;
              const float* i = in.data() + static_cast<size_t>(g.at(ix, iy, iz)) * cin;
              const float* w = l.w.data() + static_cast<size_t>((kx * 3 + ky) * 3 + kz) * cin * l.cout;
              for (int ci = 0; ci < cin; ++ci)
                for (int co = 0; co < l.cout; ++co) o[co] += i[ci] * w[ci * l.cout + co];
            }
        if (relu)
          for (int co = 0; co < l.cout; ++co) o[co] = std::max(0.f, o[co]);
      }
}

void maxpool2(const std::vector<float>& in, Dims g, int c, std::vector<float>* out) {
  const Dims h{g.x / 2, g.y / 2, g.z / 2};
  out->assign(static_cast<size_t>(h.count()) * c, -INFINITY);
  for (int x = 0; x < g.x; ++x)
    for (int y = 0; y < g.y; ++y)
      for (int z = 0; z < g.z; ++z)
        for (int k = 0; k < c; ++k) {
          float& o = (*out)[static_cast<size_t>(h.at(x / 2, y / 2, z / 2)) * c + k];
          o = std::max(o, in[static_cast<size_t>(g.at(x, y, z)) * c + k]);
        }
}

void dense(const float* in, const DenseLayer& l, bool relu, float* out) {
  for (int o = 0; o < l.out; ++o) out[o] = l.b[o];
  for (int i = 0; i < l.in; ++i)
    for (int o = 0; o < l.out; ++o) out[o] += in[i] * l.w[static_cast<size_t>(i) * l.out + o];
  if (relu)
    for (int o = 0; o < l.out; ++o) out[o] = std::max(0.f, out[o]);
}

// Transposed convolution as a scatter: input i reaches outputs stride*i + k - pad.
void deconv(const std::vector<float>& in, Dims g, int stride, int pad, const ConvLayer& l, std::vector<float>* out) {
  const Dims o{g.x * stride, g.y * stride, g.z * stride};
  out->assign(static_cast<size_t>(o.count()) * l.cout, 0.f);
  for (int x = 0; x < g.x; ++x)
    for (int y = 0; y < g.y; ++y)
      for (int z = 0; z < g.z; ++z) {
        const float* i = in.data() + static_cast<size_t>(g.at(x, y, z)) * l.cin;
        for (int kx = 0; kx < 3; ++kx)
          for (int ky = 0; ky < 3; ++ky)
            for (int kz = 0; kz < 3; ++kz) {
              const int ox = stride * x + kx - pad, oy = stride * y + ky - pad, oz = stride * z + kz - pad;
              if (ox < 0 || oy < 0 || oz < 0 || ox >= o.x || oy >= o.y || oz >= o.z) continue;
              float* d = out->data() + static_cast<size_t>(o.at(ox, oy, oz)) * l.cout;
              const float* w = l.w.data() + static_cast<size_t>((kx * 3 + ky) * 3 + kz) * l.cin * l.cout;
              for (int ci = 0; ci < l.cin; ++ci)
                for (int co = 0; co < l.cout; ++co) d[co] += i[ci] * w[ci * l.cout + co];
            }
      }
}

void relu_all(std::vector<float>* v) {
  for (auto& x : *v) x = std::max(0.f, x);
}

}  // namespace

void compute_int8_background(const Model& m, Background* bg);

Background compute_background(const Model& m) {
  Background bg;
  std::vector<float> zero(kGridVoxels, 0.f), c1, p1, c2pre;
  conv_same(zero, {32, 32, 16}, 1, m.conv1, true, &c1);
  bg.conv1.assign(c1.begin(), c1.begin() + 32);
  maxpool2(c1, {32, 32, 16}, 32, &p1);
  conv_same(p1, {16, 16, 8}, 32, m.conv2, false, &bg.conv2_pre);
  bg.conv2 = bg.conv2_pre;
  relu_all(&bg.conv2);
  maxpool2(bg.conv2, {16, 16, 8}, 64, &bg.pool2);
  conv_same(bg.pool2, {8, 8, 4}, 64, m.conv3, false, &bg.conv3_pre);
  bg.conv3 = bg.conv3_pre;
  relu_all(&bg.conv3);
  if (m.has_int8) compute_int8_background(m, &bg);
  return bg;
}

void reference_describe(const Model& m, const SegmentGrid& grid, float* out) {
  std::vector<float> in(kGridVoxels), c1, p1, c2, p2, c3;
  for (int i = 0; i < kGridVoxels; ++i) in[i] = grid.occupancy[i] ? 1.f : 0.f;
  conv_same(in, {32, 32, 16}, 1, m.conv1, true, &c1);
  maxpool2(c1, {32, 32, 16}, 32, &p1);
  conv_same(p1, {16, 16, 8}, 32, m.conv2, true, &c2);
  maxpool2(c2, {16, 16, 8}, 64, &p2);
  conv_same(p2, {8, 8, 4}, 64, m.conv3, true, &c3);
  c3.insert(c3.end(), grid.scale.begin(), grid.scale.end());
  std::vector<float> h(512);
  dense(c3.data(), m.dense1, true, h.data());
  dense(h.data(), m.dense2, true, out);
  standardize(m, out, 1);
}

void reference_decode(const Model& m, const float* descriptor, float* out) {
  std::vector<float> h(8192), d1, d2, d3;
  dense(descriptor, m.dec_dense, true, h.data());
  deconv(h, {8, 8, 4}, 2, 0, m.deconv1, &d1);
  relu_all(&d1);
  deconv(d1, {16, 16, 8}, 2, 0, m.deconv2, &d2);
  relu_all(&d2);
  deconv(d2, {32, 32, 16}, 1, 1, m.deconv3, &d3);
  for (int i = 0; i < kGridVoxels; ++i) out[i] = 1.f / (1.f + std::exp(-d3[i]));
}

void reference_classify(const Model& m, const float* descriptor, float* logits) {
  std::vector<float> h(64);
  dense(descriptor, m.sem1, true, h.data());
  dense(h.data(), m.sem2, false, logits);
}

}  // namespace segmap::kernels

// ---- int8 ----
namespace segmap::kernels {
namespace {

std::vector<uint8_t> quantize_all(const std::vector<float>& a, float scale) {
  std::vector<uint8_t> q(a.size());
  for (size_t i = 0; i < a.size(); ++i) q[i] = detail::quantize_u7(a[i], 1.f / scale);
  return q;
}

// Integer "same" convolution: the int32 accumulators [cells][cout].
std::vector<int32_t> conv_int8_acc(const std::vector<uint8_t>& in, Dims g, const Int8Layer& l) {
  std::vector<int32_t> acc(static_cast<size_t>(g.count()) * l.cout, 0);
  for (int x = 0; x < g.x; ++x)
    for (int y = 0; y < g.y; ++y)
      for (int z = 0; z < g.z; ++z) {
        int32_t* a = acc.data() + static_cast<size_t>(g.at(x, y, z)) * l.cout;
        for (int kx = 0; kx < 3; ++kx)
          for (int ky = 0; ky < 3; ++ky)
            for (int kz = 0; kz < 3; ++kz) {
              const int ix = x + kx - 1, iy = y + ky - 1, iz = z + kz - 1;
              if (ix < 0 || iy < 0 || iz < 0 || ix >= g.x || iy >= g.y || iz >= g.z) continue;
              const uint8_t* i = in.data() + static_cast<size_t>(g.at(ix, iy, iz)) * l.cin;
              const int8_t* w = l.w.data() + static_cast<size_t>((kx * 3 + ky) * 3 + kz) * l.cin * l.cout;
              for (int ci = 0; ci < l.cin; ++ci)
                for (int co = 0; co < l.cout; ++co) a[co] += i[ci] * w[ci * l.cout + co];
            }
      }
  return acc;
}

// The convolution, then ReLU(acc * multiplier + bias).
void conv_int8(const std::vector<uint8_t>& in, Dims g, const Int8Layer& l, const std::vector<float>& bias,
               std::vector<float>* out) {
  const std::vector<int32_t> acc = conv_int8_acc(in, g, l);
  out->resize(acc.size());
  for (size_t i = 0; i < acc.size(); ++i) {
    const int co = static_cast<int>(i % l.cout);
    (*out)[i] = detail::requantize_relu(acc[i], l.multiplier[co], bias[co]);
  }
}

// pool1 output and everything the int8 network does after it.
void int8_tail(const Model& m, const std::vector<float>& p1, const float* scale, float* out) {
  std::vector<float> c2, p2, c3;
  conv_int8(quantize_all(p1, m.q_conv2.in_scale), {16, 16, 8}, m.q_conv2, m.conv2.b, &c2);
  maxpool2(c2, {16, 16, 8}, 64, &p2);
  conv_int8(quantize_all(p2, m.q_conv3.in_scale), {8, 8, 4}, m.q_conv3, m.conv3.b, &c3);
  const std::vector<uint8_t> qx = quantize_all(c3, m.q_dense1.in_scale);
  std::vector<float> h(512);
  for (int o = 0; o < 512; ++o) {
    int32_t acc = 0;
    for (int i = 0; i < 16384; ++i) acc += qx[i] * m.q_dense1.w[static_cast<size_t>(i) * 512 + o];
    // The three scale inputs stay fp32.
    float extra = m.dense1.b[o];
    for (int j = 0; j < 3; ++j) extra += scale[j] * m.dense1.w[static_cast<size_t>(16384 + j) * 512 + o];
    h[o] = detail::requantize_relu(acc, m.q_dense1.multiplier[o], extra);
  }
  dense(h.data(), m.dense2, true, out);
  standardize(m, out, 1);
}

}  // namespace

void reference_describe_int8(const Model& m, const SegmentGrid& grid, float* out) {
  std::vector<float> in(kGridVoxels), c1, p1;
  for (int i = 0; i < kGridVoxels; ++i) in[i] = grid.occupancy[i] ? 1.f : 0.f;
  conv_same(in, {32, 32, 16}, 1, m.conv1, true, &c1);
  maxpool2(c1, {32, 32, 16}, 32, &p1);
  int8_tail(m, p1, grid.scale.data(), out);
}

void quantize_model(Model* m, const std::vector<SegmentGrid>& calibration) {
  // Largest input each int8 layer sees (all are post-ReLU, so >= 0).
  float max_p1 = 0, max_p2 = 0, max_c3 = 0;
  for (const auto& g : calibration) {
    std::vector<float> in(kGridVoxels), c1, p1, c2, p2, c3;
    for (int i = 0; i < kGridVoxels; ++i) in[i] = g.occupancy[i] ? 1.f : 0.f;
    conv_same(in, {32, 32, 16}, 1, m->conv1, true, &c1);
    maxpool2(c1, {32, 32, 16}, 32, &p1);
    conv_same(p1, {16, 16, 8}, 32, m->conv2, true, &c2);
    maxpool2(c2, {16, 16, 8}, 64, &p2);
    conv_same(p2, {8, 8, 4}, 64, m->conv3, true, &c3);
    for (float v : p1) max_p1 = std::max(max_p1, v);
    for (float v : p2) max_p2 = std::max(max_p2, v);
    for (float v : c3) max_c3 = std::max(max_c3, v);
  }
  auto layer = [](Int8Layer& q, const std::vector<float>& w, int rows, int cout, float max_in) {
    q.w.resize(static_cast<size_t>(rows) * cout);
    q.w_scale.assign(cout, 0.f);
    for (int r = 0; r < rows; ++r)
      for (int co = 0; co < cout; ++co) q.w_scale[co] = std::max(q.w_scale[co], std::abs(w[static_cast<size_t>(r) * cout + co]));
    for (auto& s : q.w_scale) s = s > 0 ? s / 127.f : 1.f;
    for (int r = 0; r < rows; ++r)
      for (int co = 0; co < cout; ++co)
        q.w[static_cast<size_t>(r) * cout + co] =
            static_cast<int8_t>(std::lround(w[static_cast<size_t>(r) * cout + co] / q.w_scale[co]));
    q.in_scale = max_in > 0 ? max_in / 127.f : 1.f;
  };
  layer(m->q_conv2, m->conv2.w, 27 * 32, 64, max_p1);
  layer(m->q_conv3, m->conv3.w, 27 * 64, 64, max_p2);
  layer(m->q_dense1, m->dense1.w, 16384, 512, max_c3);  // rows 16384..16386 (scales) stay fp32
  m->has_int8 = true;
  prepare_int8(m);
}

void compute_int8_background(const Model& m, Background* bg) {
  bg->q_pool1.resize(32);
  for (int c = 0; c < 32; ++c) bg->q_pool1[c] = detail::quantize_u7(bg->conv1[c], 1.f / m.q_conv2.in_scale);
  std::vector<uint8_t> in1(2048 * 32);
  for (int v = 0; v < 2048; ++v) std::memcpy(in1.data() + v * 32, bg->q_pool1.data(), 32);
  conv_int8(in1, {16, 16, 8}, m.q_conv2, m.conv2.b, &bg->q_conv2);
  bg->q_conv2_tap.assign(27 * 64, 0);
  for (int t = 0; t < 27; ++t)
    for (int ci = 0; ci < 32; ++ci)
      for (int co = 0; co < 64; ++co)
        bg->q_conv2_tap[t * 64 + co] += bg->q_pool1[ci] * m.q_conv2.w[(static_cast<size_t>(t) * 32 + ci) * 64 + co];
  const auto acc2 = conv_int8_acc(in1, {16, 16, 8}, m.q_conv2);
  bg->q_conv2_acc.assign(acc2.begin(), acc2.end());
  std::vector<float> p2;
  maxpool2(bg->q_conv2, {16, 16, 8}, 64, &p2);
  bg->q_pool2 = quantize_all(p2, m.q_conv3.in_scale);
  conv_int8(bg->q_pool2, {8, 8, 4}, m.q_conv3, m.conv3.b, &bg->q_conv3);
  bg->q_conv3_off.assign(27 * 64, 0);
  for (int t = 0; t < 27; ++t)
    for (int ci = 0; ci < 64; ++ci)
      for (int co = 0; co < 64; ++co)
        bg->q_conv3_off[t * 64 + co] += 128 * m.q_conv3.w[(static_cast<size_t>(t) * 64 + ci) * 64 + co];
  const auto acc3 = conv_int8_acc(bg->q_pool2, {8, 8, 4}, m.q_conv3);
  bg->q_conv3_acc.assign(acc3.begin(), acc3.end());
}

}  // namespace segmap::kernels
