// The AVX-512 path (compiled with -mavx512f -mavx512bw -mavx512vl -mavx512vnni
// plus AVX2/FMA): the AVX2 kernels, with 512-bit registers where a whole
// 64-channel row fits in four of them: fp32 matrix-vector products and int8
// dot products (512-bit vpdpbusd).
#include "avx2_ops.hpp"

namespace segmap::kernels::detail {
namespace {

struct VnniDot256 {
  static constexpr int kCells = 2;
  static constexpr bool kUnsaturated = true;  // vpdpbusd sums into int32
  static __m256i dpbusd(__m256i acc, __m256i u8, __m256i s8) { return _mm256_dpbusd_epi32(acc, u8, s8); }
};

struct Avx512Ops : Avx2Ops<VnniDot256> {
  template <int COUT>
  static void sparse_matvec(float* acc, const int32_t* idx, const float* val, int n, const float* w) {
    if constexpr (COUT % 16 != 0) {
      Avx2Ops<VnniDot256>::sparse_matvec<COUT>(acc, idx, val, n, w);
    } else {
      constexpr int R = COUT / 16;
      __m512 a[R];
      for (int r = 0; r < R; ++r) a[r] = _mm512_loadu_ps(acc + 16 * r);
      for (int j = 0; j < n; ++j) {
        const __m512 v = _mm512_set1_ps(val[j]);
        const float* row = w + idx[j] * COUT;
        for (int r = 0; r < R; ++r) a[r] = _mm512_fmadd_ps(v, _mm512_loadu_ps(row + 16 * r), a[r]);
      }
      for (int r = 0; r < R; ++r) _mm512_storeu_ps(acc + 16 * r, a[r]);
    }
  }
  // (_mm512_max_ps merges into an undefined register, which GCC 12 reports as
  // maybe-uninitialized: the masked form with every lane set is the same.)
  static __m512 max16(__m512 a, __m512 b) { return _mm512_mask_max_ps(a, 0xffff, a, b); }
  // As the AVX2 pool1_cell, all eight children at once (two registers each).
  static void pool1_cell(float* pooled, const float* b1, const float* w1, const float*, const uint32_t* taps) {
    __m512 c[8][2];
    const __m512 b0 = _mm512_loadu_ps(b1), b16 = _mm512_loadu_ps(b1 + 16);
    uint32_t any = 0;
    for (int ch = 0; ch < 8; ++ch) {
      c[ch][0] = b0;
      c[ch][1] = b16;
      any |= taps[ch];
    }
    for (; any != 0; any &= any - 1) {
      const int t = __builtin_ctz(any);
      const __m512 r0 = _mm512_loadu_ps(w1 + t * 32), r1 = _mm512_loadu_ps(w1 + t * 32 + 16);
      for (int ch = 0; ch < 8; ++ch) {
        const __mmask16 m = static_cast<__mmask16>(-static_cast<int>(taps[ch] >> t & 1u));
        c[ch][0] = _mm512_mask_add_ps(c[ch][0], m, c[ch][0], r0);
        c[ch][1] = _mm512_mask_add_ps(c[ch][1], m, c[ch][1], r1);
      }
    }
    const __m512 zero = _mm512_setzero_ps();
    __m512 p0 = max16(c[0][0], zero), p1 = max16(c[0][1], zero);
    for (int ch = 1; ch < 8; ++ch) {
      p0 = max16(p0, max16(c[ch][0], zero));
      p1 = max16(p1, max16(c[ch][1], zero));
    }
    _mm512_storeu_ps(pooled, p0);
    _mm512_storeu_ps(pooled + 16, p1);
  }
  // As the AVX2 deconv_cells, four cells with 32 outputs in two registers each.
  static constexpr int kDeconvCells = 4;
  template <int M>
  static void deconv_cells(float* acc, const float* in, const float* w) {
    __m512 a[M][2];
    for (int m = 0; m < M; ++m)
      for (int r = 0; r < 2; ++r) a[m][r] = _mm512_loadu_ps(acc + m * 32 + 16 * r);
    for (int ci = 0; ci < 32; ++ci) {
      __m512 wv[2];
      for (int r = 0; r < 2; ++r) {
        wv[r] = _mm512_loadu_ps(w + ci * 32 + 16 * r);
        __asm__("" : "+v"(wv[r]));
      }
      for (int m = 0; m < M; ++m) {
        const __m512 v = _mm512_set1_ps(in[m * 32 + ci]);
        for (int r = 0; r < 2; ++r) a[m][r] = _mm512_fmadd_ps(v, wv[r], a[m][r]);
      }
    }
    for (int m = 0; m < M; ++m)
      for (int r = 0; r < 2; ++r) _mm512_storeu_ps(acc + m * 32 + 16 * r, a[m][r]);
  }
  // As the AVX2 scatter_tap2, all 64 outputs in four registers per input.
  template <int CIN>
  static void scatter_tap2(int32_t* const* out, const uint8_t* const* x, const int8_t* w, const int32_t* bgt) {
    constexpr int G = CIN / 4;
    __m512i a0[4], a1[4];
    for (int r = 0; r < 4; ++r) a0[r] = a1[r] = _mm512_setzero_si512();
    for (int g = 0; g < G; ++g) {
      int32_t f0, f1;
      std::memcpy(&f0, x[0] + 4 * g, 4);
      std::memcpy(&f1, x[1] + 4 * g, 4);
      const __m512i x0 = _mm512_set1_epi32(f0), x1 = _mm512_set1_epi32(f1);
      for (int r = 0; r < 4; ++r) {
        __m512i wv = _mm512_loadu_si512(w + g * 256 + 64 * r);
        __asm__("" : "+v"(wv));  // one load for both inputs
        a0[r] = _mm512_dpbusd_epi32(a0[r], x0, wv);
        a1[r] = _mm512_dpbusd_epi32(a1[r], x1, wv);
      }
    }
    for (int r = 0; r < 4; ++r) {
      const __m512i b = _mm512_loadu_si512(bgt + 16 * r);
      _mm512_storeu_si512(out[0] + 16 * r, _mm512_add_epi32(_mm512_loadu_si512(out[0] + 16 * r), _mm512_sub_epi32(a0[r], b)));
      _mm512_storeu_si512(out[1] + 16 * r, _mm512_add_epi32(_mm512_loadu_si512(out[1] + 16 * r), _mm512_sub_epi32(a1[r], b)));
    }
  }
  // As the AVX2 dense_rows, four input rows with all 64 outputs each.
  static constexpr int kDenseSegments = 4;
  template <int NB>
  static void dense_rows(int32_t* acc, const uint8_t* const* x, const int8_t* w, int groups, int stride) {
    if constexpr (NB == 1) {
      if (groups % 2 == 0) {  // one row: two halves of the groups as two streams and eight chains
        const int half = groups / 2;
        __m512i a[4], b[4];
        for (int r = 0; r < 4; ++r) a[r] = b[r] = _mm512_setzero_si512();
        const int8_t* wa = w;
        const int8_t* wb = w + static_cast<long>(half) * stride;
        for (int g = 0; g < half; ++g, wa += stride, wb += stride) {
          int32_t fa, fb;
          std::memcpy(&fa, x[0] + 4 * g, 4);
          std::memcpy(&fb, x[0] + 4 * (g + half), 4);
          const __m512i xa = _mm512_set1_epi32(fa), xb = _mm512_set1_epi32(fb);
          for (int r = 0; r < 4; ++r) {
            a[r] = _mm512_dpbusd_epi32(a[r], xa, _mm512_loadu_si512(wa + 64 * r));
            b[r] = _mm512_dpbusd_epi32(b[r], xb, _mm512_loadu_si512(wb + 64 * r));
          }
        }
        for (int r = 0; r < 4; ++r) _mm512_storeu_si512(acc + 16 * r, _mm512_add_epi32(a[r], b[r]));
        return;
      }
    }
    __m512i a[NB][4];
    for (int k = 0; k < NB; ++k)
      for (int r = 0; r < 4; ++r) a[k][r] = _mm512_setzero_si512();
    const int8_t* wg = w;
    for (int g = 0; g < groups; ++g, wg += stride) {
      __m512i wv[4];
      for (int r = 0; r < 4; ++r) {
        wv[r] = _mm512_loadu_si512(wg + 64 * r);
        if constexpr (NB > 1) __asm__("" : "+v"(wv[r]));
      }
      for (int k = 0; k < NB; ++k) {
        int32_t f;
        std::memcpy(&f, x[k] + 4 * g, 4);
        const __m512i xb = _mm512_set1_epi32(f);
        for (int r = 0; r < 4; ++r) a[k][r] = _mm512_dpbusd_epi32(a[k][r], xb, wv[r]);
      }
    }
    for (int k = 0; k < NB; ++k)
      for (int r = 0; r < 4; ++r) _mm512_storeu_si512(acc + k * 64 + 16 * r, a[k][r]);
  }
  static void rows_axpy(float* h, const float* x, const float* w, int out, int r0, int r1) {
    int o = 0;
    for (; o + 64 <= out; o += 64) {
      __m512 a[4];
      for (int k = 0; k < 4; ++k) a[k] = _mm512_loadu_ps(h + o + 16 * k);
      for (int r = r0; r < r1; ++r) {
        if (x[r] == 0.f) continue;
        const __m512 v = _mm512_set1_ps(x[r]);
        const float* row = w + static_cast<long>(r) * out + o;
        for (int k = 0; k < 4; ++k) a[k] = _mm512_fmadd_ps(v, _mm512_loadu_ps(row + 16 * k), a[k]);
      }
      for (int k = 0; k < 4; ++k) _mm512_storeu_ps(h + o + 16 * k, a[k]);
    }
    for (; o < out; ++o)
      for (int r = r0; r < r1; ++r) h[o] += x[r] * w[static_cast<long>(r) * out + o];
  }
};

}  // namespace

PathKernels avx512_kernels() { return make_kernels<Avx512Ops>(); }

}  // namespace segmap::kernels::detail
