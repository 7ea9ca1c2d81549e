// The portable path: the same algorithm as the AVX2 one, in plain loops
// compiled for baseline x86-64 (runs anywhere; the compiler vectorises for SSE2).
#include "path_impl.inl"

namespace segmap::kernels::detail {
namespace {

struct GenericOps {
  static void add(float* a, const float* b, int n) { for (int i = 0; i < n; ++i) a[i] += b[i]; }
  static void sub(float* a, const float* b, int n) { for (int i = 0; i < n; ++i) a[i] -= b[i]; }
  static void relu(float* a, int n) { for (int i = 0; i < n; ++i) a[i] = fmax0(a[i], 0.f); }
  static void max_into(float* a, const float* b, int n) { for (int i = 0; i < n; ++i) a[i] = fmax0(a[i], b[i]); }
  // pooled[32] = max over eight children of ReLU(b1 + sum of W1 rows of the
  // set bits of taps[child], in tap order), or bg1 for a child with none.
  static void pool1_cell(float* pooled, const float* b1, const float* w1, const float* bg1, const uint32_t* taps) {
    float child[32];
    for (int k = 0; k < 32; ++k) pooled[k] = -INFINITY;
    for (int ch = 0; ch < 8; ++ch) {
      if (taps[ch] == 0) {
        max_into(pooled, bg1, 32);
        continue;
      }
      for (int k = 0; k < 32; ++k) child[k] = b1[k];
      for (uint32_t t = taps[ch]; t != 0; t &= t - 1) add(child, w1 + __builtin_ctz(t) * 32, 32);
      relu(child, 32);
      max_into(pooled, child, 32);
    }
  }
  template <int CIN, int COUT>
  static void matvec(float* acc, const float* x, const float* w) {
    for (int ci = 0; ci < CIN; ++ci) {
      const float v = x[ci];
      if (v == 0.f) continue;
      for (int co = 0; co < COUT; ++co) acc[co] += v * w[ci * COUT + co];
    }
  }
  template <int COUT>
  static void sparse_matvec(float* acc, const int32_t* idx, const float* val, int n, const float* w) {
    for (int j = 0; j < n; ++j) {
      const float v = val[j];
      const float* row = w + idx[j] * COUT;
      for (int co = 0; co < COUT; ++co) acc[co] += v * row[co];
    }
  }
  // acc[m][32] += in[m * 32 + ci] . w[ci][32] for M consecutive input cells.
  static constexpr int kDeconvCells = 1;
  template <int M>
  static void deconv_cells(float* acc, const float* in, const float* w) {
    for (int m = 0; m < M; ++m) matvec<32, 32>(acc + m * 32, in + m * 32, w);
  }
  // sum over 27 taps t and 32 channels of base[off[t] + ci] * w[t][ci].
  static float dot_taps(const float* base, const int32_t* off, const float* w) {
    float a[32] = {};  // one partial sum per channel: the loop vectorises
    for (int t = 0; t < 27; ++t)
      for (int ci = 0; ci < 32; ++ci) a[ci] += base[off[t] + ci] * w[t * 32 + ci];
    float s = 0.f;
    for (int ci = 0; ci < 32; ++ci) s += a[ci];
    return s;
  }
  // acc[COUT] += sum over `groups` of 4 inputs x[4g..4g+3] . w[g][co][0..3] (w rows `stride` bytes apart).
  template <int COUT>
  static void dot_u8s8(int32_t* acc, const uint8_t* x, const int8_t* w, int groups, int stride) {
    for (int g = 0; g < groups; ++g) {
      const int8_t* wg = w + static_cast<long>(g) * stride;
      for (int co = 0; co < COUT; ++co)
        for (int j = 0; j < 4; ++j) acc[co] += x[4 * g + j] * wg[co * 4 + j];
    }
  }
  static constexpr bool kUnsaturatedDot = true;  // plain integer arithmetic
  // acc[k][64] = sum over groups of x[k][4g..4g+3] . w[g][co][0..3], for NB input rows x[k].
  static constexpr int kDenseSegments = 1;
  template <int NB>
  static void dense_rows(int32_t* acc, const uint8_t* const* x, const int8_t* w, int groups, int stride) {
    for (int k = 0; k < NB; ++k) {
      for (int co = 0; co < 64; ++co) acc[k * 64 + co] = 0;
      dot_u8s8<64>(acc + k * 64, x[k], w, groups, stride);
    }
  }
  // out[k][64] += W . x[k] - bgt for the two inputs k = 0, 1 (one tap's W).
  template <int CIN>
  static void scatter_tap2(int32_t* const* out, const uint8_t* const* x, const int8_t* w, const int32_t* bgt) {
    for (int k = 0; k < 2; ++k) {
      for (int co = 0; co < 64; ++co) out[k][co] -= bgt[co];
      dot_u8s8<64>(out[k], x[k], w, CIN / 4, 64 * 4);
    }
  }
  static void quantize(const float* a, uint8_t* q, int n, float inv) {
    for (int i = 0; i < n; ++i) q[i] = quantize_u7(a[i], inv);
  }
  // out = ReLU(acc * m + offset); out may alias offset.
  static void requantize(const int32_t* acc, const float* m, const float* offset, float* out, int n) {
    for (int i = 0; i < n; ++i) out[i] = requantize_relu(acc[i], m[i], offset[i]);
  }
  static void rows_axpy(float* h, const float* x, const float* w, int out, int r0, int r1) {
    for (int r = r0; r < r1; ++r) {
      const float v = x[r];
      if (v == 0.f) continue;
      const float* row = w + static_cast<long>(r) * out;
      for (int o = 0; o < out; ++o) h[o] += v * row[o];
    }
  }
};

}  // namespace

PathKernels generic_kernels() { return make_kernels<GenericOps>(); }

}  // namespace segmap::kernels::detail
