// The network as plain dense loops: slow and obviously right. Tests compare
// every optimised path against these.
#include <cmath>
#include <cstring>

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
