// The inference algorithm, written once over an Ops policy (scalar loops or
// intrinsics) and included by each path_*.cpp. Everything here has internal
// linkage, so each translation unit keeps its own, ISA-flagged, copy.
#include <cmath>
#include <cstring>

#include <emmintrin.h>  // SSE2, baseline x86-64: the occupancy bit masks

#include "paths.hpp"
#include "quant.hpp"

namespace segmap::kernels::detail {
namespace {

inline int imax(int a, int b) { return a > b ? a : b; }
inline float fmax0(float a, float b) { return a > b ? a : b; }

// Grid indices: x-major, z fastest.
inline int at1(int x, int y, int z) { return (x * 32 + y) * 16 + z; }
inline int at2(int x, int y, int z) { return (x * 16 + y) * 8 + z; }
inline int at3(int x, int y, int z) { return (x * 8 + y) * 4 + z; }
constexpr int tap(int dx, int dy, int dz) { return ((dx + 1) * 3 + (dy + 1)) * 3 + (dz + 1); }

// The int8 input maps of conv2 and conv3 carry a zero border one cell wide, so
// that every output cell reads all 27 taps at fixed offsets (zero padding).
inline int pad2(int x, int y, int z) { return ((x + 1) * 18 + (y + 1)) * 10 + (z + 1); }
inline int pad3(int x, int y, int z) { return ((x + 1) * 10 + (y + 1)) * 6 + (z + 1); }
struct TapOffsets {
  int32_t off[27];
  constexpr TapOffsets(int ny, int nz, int channels) : off{} {
    for (int dx = -1; dx <= 1; ++dx)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dz = -1; dz <= 1; ++dz) off[tap(dx, dy, dz)] = ((dx * ny + dy) * nz + dz) * channels;
  }
};
constexpr TapOffsets kTaps2(18, 10, 32), kTaps3(10, 6, 64), kCellShift2(16, 8, 1), kCellShift3(8, 4, 1);

// The taps by which an input at coordinate c of an axis reaches an output
// (c - d inside the grid): all 27 but at the first and the last coordinate.
struct AxisReach {
  uint32_t first = 0, inner = 0, last = 0;
  constexpr explicit AxisReach(int axis) {
    for (int dx = -1; dx <= 1; ++dx)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dz = -1; dz <= 1; ++dz) {
          const int d = axis == 0 ? dx : axis == 1 ? dy : dz;
          const uint32_t bit = 1u << tap(dx, dy, dz);
          inner |= bit;
          if (d <= 0) first |= bit;
          if (d >= 0) last |= bit;
        }
  }
  constexpr uint32_t at(int c, int n) const { return c == 0 ? first : c == n - 1 ? last : inner; }
};
constexpr AxisReach kReachX(0), kReachY(1), kReachZ(2);

// out[i] = ReLU(requantised conv) for every listed cell, all 27 taps gathered
// from the zero-bordered input map (the conv3 of the saturating avx2 path).
template <typename Ops, int CIN>
void conv_int8_cells(const int32_t* list, int n, const uint8_t* in, int (*pad)(int, int, int), int ny, int nz,
                     const int32_t* off, const int8_t* w, const float* m, const float* b, float* out) {
  alignas(64) int32_t acc[64];
  for (int i = 0; i < n; ++i) {
    const int v = list[i];
    const uint8_t* base = in + pad(v / (ny * nz), v / nz % ny, v % nz) * CIN;
    for (int co = 0; co < 64; ++co) acc[co] = 0;
    for (int t = 0; t < 27; ++t) Ops::template dot_u8s8<64>(acc, base + off[t], w + t * CIN * 64, CIN / 4, 64 * 4);
    Ops::requantize(acc, m, b, out + i * 64, 64);
  }
}

// Packs the non-zero entries of v[0..n) to its front; their indices into idx.
inline int compact(float* v, int32_t* idx, int n) {
  int c = 0;
  for (int k = 0; k < n; ++k)
    if (v[k] != 0.f) { v[c] = v[k]; idx[c++] = k; }
  return c;
}

// conv1 and pool1 together, by pooled cell: a cell differs from the background
// when one of its eight children has an occupied voxel within one step. Those
// children gather bias + the taps of W1 whose input voxel is occupied (in tap
// order, the reference's order of summation); the others are the background.
// Occupancy is read as one bit mask per (x, y) column, bit z + 1 for voxel z
// (zero bits around it are the padding), so finding the taps is bit arithmetic.
// Calls on_cell(cell, pooled[32]) for every differing cell, in raster order.
template <typename Ops, typename OnCell>
void conv1_pool1(const EncoderWeights& w, const uint8_t* occ, OnCell&& on_cell) {
  uint32_t col[34][34] = {};  // columns with a one-column border
  uint32_t near[32][32];      // voxels with an occupied voxel within one step (bit z + 1)
  const __m128i zero = _mm_setzero_si128();
  bool any = false;
  for (int x = 0; x < 32; ++x)
    for (int y = 0; y < 32; ++y) {
      const __m128i v = _mm_loadu_si128(reinterpret_cast<const __m128i*>(occ + at1(x, y, 0)));
      const uint32_t m = ~static_cast<uint32_t>(_mm_movemask_epi8(_mm_cmpeq_epi8(v, zero))) & 0xffffu;
      col[x + 1][y + 1] = m << 1;
      any |= m != 0;
    }
  if (!any) return;
  for (int x = 0; x < 32; ++x)
    for (int y = 0; y < 32; ++y) {
      uint32_t m = 0;
      for (int dx = 0; dx < 3; ++dx)
        for (int dy = 0; dy < 3; ++dy) m |= col[x + dx][y + dy];
      near[x][y] = (m | m << 1 | m >> 1) & 0x1fffeu;
    }
  alignas(64) float pooled[32];
  uint32_t taps[8];
  // The three y-neighbour columns of one x-neighbour, 21 bits apart in a word:
  // a shift by z and one mask pick all three 3-voxel runs, and two shifts line
  // them up as taps dy * 3 + dz (21 - 18 = 3, 42 - 36 = 6).
  constexpr uint64_t kRuns = 7ull | 7ull << 21 | 7ull << 42;
  auto runs = [](uint64_t w, int z) {
    const uint64_t v = w >> z & kRuns;
    return static_cast<uint32_t>((v | v >> 18 | v >> 36) & 0x1ffu);
  };
  uint64_t packed[2][2][3];  // [child x][child y][dx]
  for (int cx = 0; cx < 16; ++cx)
    for (int cy = 0; cy < 16; ++cy) {
      const uint32_t cells = near[2 * cx][2 * cy] | near[2 * cx + 1][2 * cy] | near[2 * cx][2 * cy + 1] |
                             near[2 * cx + 1][2 * cy + 1];
      if (cells == 0) continue;
      for (int a = 0; a < 2; ++a)
        for (int b = 0; b < 2; ++b)
          for (int dx = 0; dx < 3; ++dx) {
            const uint32_t* c = col[2 * cx + a + dx] + 2 * cy + b;
            packed[a][b][dx] = c[0] | static_cast<uint64_t>(c[1]) << 21 | static_cast<uint64_t>(c[2]) << 42;
          }
      for (int cz = 0; cz < 8; ++cz) {
        if ((cells >> (2 * cz + 1) & 3u) == 0) continue;
        for (int ch = 0; ch < 8; ++ch) {
          const uint64_t* p = packed[ch >> 2][(ch >> 1) & 1];
          const int z = 2 * cz + (ch & 1);
          // bit tap(dx, dy, dz) set when voxel (x, y, z) + d is occupied; zero: the background
          taps[ch] = runs(p[0], z) | runs(p[1], z) << 9 | runs(p[2], z) << 18;
        }
        Ops::pool1_cell(pooled, w.b1, w.w1, w.bg1, taps);
        on_cell(at2(cx, cy, cz), cx, cy, cz, pooled);
      }
    }
}

// Cells within one step of the listed cells, in an n-grid of size gx*gy*gz.
inline int dilate(const int32_t* list, int n, int gx, int gy, int gz, int32_t* map, int32_t* out) {
  int m = 0;
  for (int i = 0; i < n; ++i) {
    const int c = list[i];
    const int cx = c / (gy * gz), cy = c / gz % gy, cz = c % gz;
    for (int dx = -1; dx <= 1; ++dx)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dz = -1; dz <= 1; ++dz) {
          const int vx = cx - dx, vy = cy - dy, vz = cz - dz;
          if (vx < 0 || vy < 0 || vz < 0 || vx >= gx || vy >= gy || vz >= gz) continue;
          const int v = (vx * gy + vy) * gz + vz;
          if (map[v] >= 0) continue;
          map[v] = m;
          out[m++] = v;
        }
  }
  return m;
}

template <typename Ops>
void encode_conv(const EncoderWeights& w, const uint8_t* occ, const EncoderScratch& s, float* x) {
  // pool1 where a child differs from the background; keep the difference.
  int n2 = 0;
  conv1_pool1<Ops>(w, occ, [&](int c, int, int, int, float* pooled) {
    const int slot = n2++;
    s.list2[slot] = c;
    float* d = s.delta1 + slot * 32;
    std::memcpy(d, pooled, 32 * sizeof(float));
    Ops::sub(d, w.bg1, 32);
    s.count1[slot] = compact(d, s.index1 + slot * 32, 32);
  });

  // conv2: background pre-activation plus the differing cells' contributions.
  const int nd2 = dilate(s.list2, n2, 16, 16, 8, s.mapd2, s.listd2);
  // Tap by tap, so that one tap's 8 KB of weights stays in L1 while every
  // differing cell adds its contribution to the output it reaches.
  for (int i = 0; i < nd2; ++i) std::memcpy(s.c2 + i * 64, w.c2pre + s.listd2[i] * 64, 64 * sizeof(float));
  for (int dx = -1; dx <= 1; ++dx)
    for (int dy = -1; dy <= 1; ++dy)
      for (int dz = -1; dz <= 1; ++dz) {
        const float* wk = w.w2 + tap(dx, dy, dz) * 32 * 64;
        for (int i = 0; i < n2; ++i) {
          const int u = s.list2[i];
          const int vx = u / (16 * 8) - dx, vy = u / 8 % 16 - dy, vz = u % 8 - dz;
          if (vx < 0 || vy < 0 || vz < 0 || vx >= 16 || vy >= 16 || vz >= 8) continue;
          Ops::template sparse_matvec<64>(s.c2 + s.mapd2[at2(vx, vy, vz)] * 64, s.index1 + i * 32, s.delta1 + i * 32,
                                          s.count1[i], wk);
        }
      }
  for (int i = 0; i < nd2; ++i) Ops::relu(s.c2 + i * 64, 64);

  // pool2 where a child was recomputed.
  int n3 = 0;
  for (int i = 0; i < nd2; ++i) {
    const int v = s.listd2[i];
    const int cx = (v / (16 * 8)) / 2, cy = (v / 8 % 16) / 2, cz = (v % 8) / 2;
    const int c = at3(cx, cy, cz);
    if (s.map3[c] >= 0) continue;
    const int slot = s.map3[c] = n3;
    s.list3[n3++] = c;
    float* d = s.delta2 + slot * 64;
    for (int k = 0; k < 64; ++k) d[k] = -INFINITY;
    for (int ch = 0; ch < 8; ++ch) {
      const int child = at2(2 * cx + (ch >> 2), 2 * cy + ((ch >> 1) & 1), 2 * cz + (ch & 1));
      const int cs = s.mapd2[child];
      Ops::max_into(d, cs >= 0 ? s.c2 + cs * 64 : w.c2 + child * 64, 64);
    }
    Ops::sub(d, w.p2 + c * 64, 64);
    s.count2[slot] = compact(d, s.index2 + slot * 64, 64);
  }

  // conv3 straight into the flattened output, which starts as the background.
  std::memcpy(x, w.c3, 256 * 64 * sizeof(float));
  const int nd3 = dilate(s.list3, n3, 8, 8, 4, s.mapd3, s.listd3);
  for (int i = 0; i < nd3; ++i) std::memcpy(x + s.listd3[i] * 64, w.c3pre + s.listd3[i] * 64, 64 * sizeof(float));
  for (int dx = -1; dx <= 1; ++dx)
    for (int dy = -1; dy <= 1; ++dy)
      for (int dz = -1; dz <= 1; ++dz) {
        const float* wk = w.w3 + tap(dx, dy, dz) * 64 * 64;
        for (int i = 0; i < n3; ++i) {
          const int u = s.list3[i];
          const int vx = u / (8 * 4) - dx, vy = u / 4 % 8 - dy, vz = u % 4 - dz;
          if (vx < 0 || vy < 0 || vz < 0 || vx >= 8 || vy >= 8 || vz >= 4) continue;
          Ops::template sparse_matvec<64>(x + at3(vx, vy, vz) * 64, s.index2 + i * 64, s.delta2 + i * 64, s.count2[i], wk);
        }
      }
  for (int i = 0; i < nd3; ++i) Ops::relu(x + s.listd3[i] * 64, 64);

  // Leave the maps as found: cost proportional to what was touched.
  for (int i = 0; i < nd2; ++i) s.mapd2[s.listd2[i]] = -1;
  for (int i = 0; i < n3; ++i) s.map3[s.list3[i]] = -1;
  for (int i = 0; i < nd3; ++i) s.mapd3[s.listd3[i]] = -1;
}

template <typename Ops>
void dense_batch(const DenseView& l, const float* x, int n, int sx, float* h, int sh, bool relu) {
  for (int b = 0; b < n; ++b) std::memcpy(h + b * sh, l.b, l.out * sizeof(float));
  // Blocks of rows stay in cache while every segment of the batch uses them.
  constexpr int kRows = 64;
  for (int r0 = 0; r0 < l.in; r0 += kRows) {
    const int r1 = r0 + kRows < l.in ? r0 + kRows : l.in;
    for (int b = 0; b < n; ++b) Ops::rows_axpy(h + b * sh, x + b * sx, l.w, l.out, r0, r1);
  }
  if (relu)
    for (int b = 0; b < n; ++b) Ops::relu(h + b * sh, l.out);
}

// Transposed convolution, stride 2, 32 -> 32 channels, + ReLU, as a gather:
// output o collects inputs i with o = 2i + k, so its parity picks the taps
// (k in {0, 2} for even o, {1} for odd). Outputs z, z + 2, ... of one parity
// share taps and read consecutive input cells: Ops::kDeconvCells of them at a
// time share each weight load. `in` has a zero low border ((n + 1) per axis);
// out is written at (x + 1, y + 1, z + 1) of an (oy, oz)-sized padded grid.
template <typename Ops>
void deconv2x(const float* in, int nx, int ny, int nz, const float* wt, float* out, int oy, int oz) {
  constexpr int M = Ops::kDeconvCells;
  alignas(64) float acc[M * 32];
  for (int x = 0; x < 2 * nx; ++x)
    for (int y = 0; y < 2 * ny; ++y)
      for (int pz = 0; pz < 2; ++pz)
        for (int j0 = 0; j0 < nz; j0 += M) {
          for (int k = 0; k < M * 32; ++k) acc[k] = 0.f;
          for (int kx = (x & 1); kx < 3; kx += 2)
            for (int ky = (y & 1); ky < 3; ky += 2)
              for (int kz = pz; kz < 3; kz += 2) {
                const int ix = (x - kx) / 2, iy = (y - ky) / 2, iz = (pz + 2 * j0 - kz) / 2;  // >= -1
                const float* base = in + (((ix + 1) * (ny + 1) + (iy + 1)) * (nz + 1) + (iz + 1)) * 32;
                Ops::template deconv_cells<M>(acc, base, wt + ((kx * 3 + ky) * 3 + kz) * 32 * 32);
              }
          for (int m = 0; m < M; ++m) {
            float* o = out + (((x + 1) * oy + (y + 1)) * oz + (pz + 2 * (j0 + m) + 1)) * 32;
            std::memcpy(o, acc + m * 32, 32 * sizeof(float));
            Ops::relu(o, 32);
          }
        }
}

template <typename Ops>
void decode(const DecoderWeights& w, const float* desc, const DecoderScratch& s, float* out) {
  dense_batch<Ops>(w.dense, desc, 1, 0, s.h, 0, true);
  for (int x = 0; x < 8; ++x)
    for (int y = 0; y < 8; ++y)
      std::memcpy(s.hp + (((x + 1) * 9 + (y + 1)) * 5 + 1) * 32, s.h + (x * 8 + y) * 4 * 32, 4 * 32 * sizeof(float));
  deconv2x<Ops>(s.hp, 8, 8, 4, w.w1, s.d1p, 17, 9);
  deconv2x<Ops>(s.d1p, 16, 16, 8, w.w2, s.d2p, 34, 18);
  // Stride 1, one output channel: output o collects inputs o + 1 - k, all
  // inside the padded grid; each voxel sums 27 taps x 32 channels.
  static constexpr TapOffsets kTaps(34, 18, 32);  // offset of input o + d for tap(d)
  alignas(64) float w3[27 * 32];
  for (int dx = -1; dx <= 1; ++dx)  // tap(d) reads input o + d: kernel index k = 1 - d
    for (int dy = -1; dy <= 1; ++dy)
      for (int dz = -1; dz <= 1; ++dz)
        std::memcpy(w3 + tap(dx, dy, dz) * 32, w.w3 + (((1 - dx) * 3 + (1 - dy)) * 3 + (1 - dz)) * 32, 32 * sizeof(float));
  for (int x = 0; x < 32; ++x)
    for (int y = 0; y < 32; ++y)
      for (int z = 0; z < 16; ++z) {
        const float a = Ops::dot_taps(s.d2p + (((x + 1) * 34 + (y + 1)) * 18 + (z + 1)) * 32, kTaps.off, w3);
        out[at1(x, y, z)] = 1.f / (1.f + std::exp(-a));
      }
}

template <typename Ops>
void encode_conv_int8(const EncoderWeights& w, const Int8Weights& q, const uint8_t* occ, const EncoderScratch& s,
                      float* x) {
  // pool1 where a child differs, quantised into conv2's input map.
  int n2 = 0;
  conv1_pool1<Ops>(w, occ, [&](int c, int cx, int cy, int cz, float* pooled) {
    s.list2[n2++] = c;
    Ops::quantize(pooled, s.qin1 + pad2(cx, cy, cz) * 32, 32, q.inv2);
  });
  float pooled[64];
  // conv2: the background's integer accumulators, corrected where an input
  // differs. W.q(u) - W.q_bg = W.q(u) - (one tap's share): exact in integers,
  // and unsigned inputs as vpmaddubsw/vpdpbusd need. Tap by tap, so that one
  // tap's 2 KB of weights stay in L1 while every differing input (about a fifth
  // of the cells) adds to the output it reaches; within a tap no two inputs
  // share an output, so the updates are independent. Two inputs per weight load.
  const int nd2 = dilate(s.list2, n2, 16, 16, 8, s.mapd2, s.listd2);
  // Accumulators by cell (no slot lookup in the loop below), set for the cells that can differ.
  for (int i = 0; i < nd2; ++i)
    std::memcpy(s.acc2 + s.listd2[i] * 64, q.c2acc + s.listd2[i] * 64, 64 * sizeof(int32_t));
  // Per input: its cell, its padded input row and which taps reach an output.
  for (int i = 0; i < n2; ++i) {
    const int u = s.list2[i];
    const int ux = u / (16 * 8), uy = u / 8 % 16, uz = u % 8;
    s.reach2[i] = kReachX.at(ux, 16) & kReachY.at(uy, 16) & kReachZ.at(uz, 8);
    s.row2[i] = s.qin1 + pad2(ux, uy, uz) * 32;
  }
  // Zeroed: its sums are discarded, but must not grow from indeterminate values (UBSan).
  alignas(64) int32_t spare[64] = {};
  for (int t = 0; t < 27; ++t) {
    const int shift = kCellShift2.off[t];  // cell index of v = u - d
    int m = 0;
    for (int i = 0; i < n2; ++i) {
      if ((s.reach2[i] >> t & 1u) == 0) continue;
      s.tap_out[m] = s.acc2 + (s.list2[i] - shift) * 64;
      s.tap_in[m++] = s.row2[i];
    }
    if (m % 2 != 0) {  // an even count: the last pair's second half writes to a spare
      s.tap_out[m] = spare;
      s.tap_in[m++] = s.tap_in[0];
    }
    for (int k = 0; k < m; k += 2)
      Ops::template scatter_tap2<32>(s.tap_out + k, s.tap_in + k, q.w2 + t * 32 * 64, q.c2tap + t * 64);
  }
  for (int i = 0; i < nd2; ++i) Ops::requantize(s.acc2 + s.listd2[i] * 64, q.m2, q.b2, s.c2 + i * 64, 64);
  // pool2 where a child was recomputed, quantised into conv3's input map.
  int n3 = 0;
  for (int i = 0; i < nd2; ++i) {
    const int v = s.listd2[i];
    const int cx = (v / (16 * 8)) / 2, cy = (v / 8 % 16) / 2, cz = (v % 8) / 2;
    const int c = at3(cx, cy, cz);
    if (s.map3[c] >= 0) continue;
    s.map3[c] = n3;
    s.list3[n3++] = c;
    for (int k = 0; k < 64; ++k) pooled[k] = -INFINITY;
    for (int ch = 0; ch < 8; ++ch) {
      const int child = at2(2 * cx + (ch >> 2), 2 * cy + ((ch >> 1) & 1), 2 * cz + (ch & 1));
      const int cs = s.mapd2[child];
      Ops::max_into(pooled, cs >= 0 ? s.c2 + cs * 64 : q.c2bg + child * 64, 64);
    }
    Ops::quantize(pooled, s.qin2 + pad3(cx, cy, cz) * 64, 64, q.inv3);
  }
  std::memcpy(x, q.c3bg, 256 * 64 * sizeof(float));
  const int nd3 = dilate(s.list3, n3, 8, 8, 4, s.mapd3, s.listd3);
  if constexpr (Ops::kUnsaturatedDot) {
    // conv3 as conv2: background accumulators corrected from the differing
    // inputs, but its background input varies by cell, so the difference
    // itself goes in, shifted into u8: W.(d + 128) - 128 * sum(W) = W.d (exact,
    // as vpdpbusd does not saturate; vpmaddubsw would, so that path gathers).
    int32_t* acc3 = s.acc2;  // conv2's are spent; by cell [256][64]
    for (int i = 0; i < nd3; ++i)
      std::memcpy(acc3 + s.listd3[i] * 64, q.c3acc + s.listd3[i] * 64, 64 * sizeof(int32_t));
    for (int i = 0; i < n3; ++i) {
      const int c = s.list3[i];
      const int cx = c / (8 * 4), cy = c / 4 % 8, cz = c % 4;
      s.reach2[i] = kReachX.at(cx, 8) & kReachY.at(cy, 8) & kReachZ.at(cz, 4);
      const uint8_t* now = s.qin2 + pad3(cx, cy, cz) * 64;
      const uint8_t* was = q.p2bg + c * 64;
      uint8_t* d = s.qd3 + i * 64;
      for (int k = 0; k < 64; ++k) d[k] = static_cast<uint8_t>(now[k] - was[k] + 128);
      s.row2[i] = d;
    }
    alignas(64) int32_t spare[64] = {};  // discarded sums, from zero (as conv2's)
    for (int t = 0; t < 27; ++t) {
      const int shift = kCellShift3.off[t];
      int m = 0;
      for (int i = 0; i < n3; ++i) {
        if ((s.reach2[i] >> t & 1u) == 0) continue;
        s.tap_out[m] = acc3 + (s.list3[i] - shift) * 64;
        s.tap_in[m++] = s.row2[i];
      }
      if (m % 2 != 0) {
        s.tap_out[m] = spare;
        s.tap_in[m++] = s.tap_in[0];
      }
      for (int k = 0; k < m; k += 2)
        Ops::template scatter_tap2<64>(s.tap_out + k, s.tap_in + k, q.w3 + t * 64 * 64, q.c3off + t * 64);
    }
    for (int i = 0; i < nd3; ++i) Ops::requantize(acc3 + s.listd3[i] * 64, q.m3, q.b3, x + s.listd3[i] * 64, 64);
  } else {
    alignas(64) float c3[256 * 64];
    conv_int8_cells<Ops, 64>(s.listd3, nd3, s.qin2, pad3, 8, 4, kTaps3.off, q.w3, q.m3, q.b3, c3);
    for (int i = 0; i < nd3; ++i) std::memcpy(x + s.listd3[i] * 64, c3 + i * 64, 64 * sizeof(float));
  }
  // Restore the input maps to the background and the index maps to -1.
  for (int i = 0; i < n2; ++i) {
    const int c = s.list2[i];
    std::memcpy(s.qin1 + pad2(c / (16 * 8), c / 8 % 16, c % 8) * 32, q.p1bg, 32);
  }
  for (int i = 0; i < n3; ++i) {
    const int c = s.list3[i];
    std::memcpy(s.qin2 + pad3(c / (8 * 4), c / 4 % 8, c % 4) * 64, q.p2bg + c * 64, 64);
  }
  for (int i = 0; i < nd2; ++i) s.mapd2[s.listd2[i]] = -1;
  for (int i = 0; i < n3; ++i) s.map3[s.list3[i]] = -1;
  for (int i = 0; i < nd3; ++i) s.mapd3[s.listd3[i]] = -1;
}

template <typename Ops>
void dense1_int8(const Int8Weights& q, const float* x, int n, int sx, uint8_t* qx, float* h, int sh) {
  alignas(64) int32_t acc[Ops::kDenseSegments * 64];
  for (int b = 0; b < n; ++b) {
    const float* xb = x + static_cast<long>(b) * sx;
    Ops::quantize(xb, qx + static_cast<long>(b) * 16384, 16384, q.inv1);
    // The three scale inputs stay fp32: bias + s . W[16384..16386], as the reference sums it.
    float* hb = h + static_cast<long>(b) * sh;
    for (int o = 0; o < 512; ++o) {
      float e = q.dense1_b[o];
      for (int j = 0; j < 3; ++j) e += xb[16384 + j] * q.dense1_w[static_cast<long>(16384 + j) * 512 + o];
      hb[o] = e;
    }
  }
  // Output tiles outermost, Ops::kDenseSegments segments at a time in
  // registers: each 64-output weight row is loaded once for all of them, so the
  // 8 MB of int8 weights stream once per that many segments, not per segment.
  constexpr int NB = Ops::kDenseSegments;
  for (int t = 0; t < 512; t += 64) {
    int b = 0;
    for (; b + NB <= n; b += NB) {
      const uint8_t* xs[NB];
      for (int k = 0; k < NB; ++k) xs[k] = qx + static_cast<long>(b + k) * 16384;
      Ops::template dense_rows<NB>(acc, xs, q.w1 + static_cast<long>(t) * 16384, 4096, 64 * 4);
      for (int k = 0; k < NB; ++k) {
        float* hb = h + static_cast<long>(b + k) * sh + t;
        Ops::requantize(acc + k * 64, q.m1 + t, hb, hb, 64);
      }
    }
    for (; b < n; ++b) {
      const uint8_t* xs[1] = {qx + static_cast<long>(b) * 16384};
      Ops::template dense_rows<1>(acc, xs, q.w1 + static_cast<long>(t) * 16384, 4096, 64 * 4);
      float* hb = h + static_cast<long>(b) * sh + t;
      Ops::requantize(acc, q.m1 + t, hb, hb, 64);
    }
  }
}

template <typename Ops>
PathKernels make_kernels() {
  return {&encode_conv<Ops>, &dense_batch<Ops>, &decode<Ops>, &encode_conv_int8<Ops>, &dense1_int8<Ops>};
}

}  // namespace
}  // namespace segmap::kernels::detail
