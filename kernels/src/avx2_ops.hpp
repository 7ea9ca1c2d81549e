#pragma once
// The AVX2 inner kernels, shared by the AVX2 and AVX-VNNI translation units
// (which differ only in the int8 dot-product instruction). Include only from
// ISA-flagged path_*.cpp files; internal linkage.
#include <immintrin.h>

#include <cstring>

#include "path_impl.inl"

namespace segmap::kernels::detail {
namespace {

template <typename Dot>
struct Avx2Ops {
  static void add(float* a, const float* b, int n) {
    for (int i = 0; i < n; i += 8) _mm256_storeu_ps(a + i, _mm256_add_ps(_mm256_loadu_ps(a + i), _mm256_loadu_ps(b + i)));
  }
  static void sub(float* a, const float* b, int n) {
    for (int i = 0; i < n; i += 8) _mm256_storeu_ps(a + i, _mm256_sub_ps(_mm256_loadu_ps(a + i), _mm256_loadu_ps(b + i)));
  }
  static void relu(float* a, int n) {
    const __m256 z = _mm256_setzero_ps();
    int i = 0;
    for (; i + 8 <= n; i += 8) _mm256_storeu_ps(a + i, _mm256_max_ps(_mm256_loadu_ps(a + i), z));
    for (; i < n; ++i) a[i] = fmax0(a[i], 0.f);
  }
  static void max_into(float* a, const float* b, int n) {
    for (int i = 0; i < n; i += 8) _mm256_storeu_ps(a + i, _mm256_max_ps(_mm256_loadu_ps(a + i), _mm256_loadu_ps(b + i)));
  }
  // pooled[32] = max over eight children of ReLU(b1 + sum of W1 rows of the
  // set bits of taps[child], in tap order); a child with none is ReLU(b1), the
  // background. Two children at a time, over the taps any of them has: each
  // adds a row or +0 (masked), so no per-child loop exits to mispredict and the
  // two dependency chains overlap. Exact: x + 0 = x.
  static void pool1_cell(float* pooled, const float* b1, const float* w1, const float*, const uint32_t* taps) {
    const __m256 zero = _mm256_setzero_ps();
    __m256 p[4];
    for (int r = 0; r < 4; ++r) p[r] = zero;  // ReLU outputs are >= 0
    for (int ch = 0; ch < 8; ch += 2) {
      __m256 a[4], b[4];
      for (int r = 0; r < 4; ++r) a[r] = b[r] = _mm256_loadu_ps(b1 + 8 * r);
      const uint32_t ta = taps[ch], tb = taps[ch + 1];
      for (uint32_t any = ta | tb; any != 0; any &= any - 1) {
        const int t = __builtin_ctz(any);
        const __m256 ma = _mm256_castsi256_ps(_mm256_set1_epi32(-static_cast<int>(ta >> t & 1u)));
        const __m256 mb = _mm256_castsi256_ps(_mm256_set1_epi32(-static_cast<int>(tb >> t & 1u)));
        const float* row = w1 + t * 32;
        for (int r = 0; r < 4; ++r) {
          const __m256 w = _mm256_loadu_ps(row + 8 * r);
          a[r] = _mm256_add_ps(a[r], _mm256_and_ps(w, ma));
          b[r] = _mm256_add_ps(b[r], _mm256_and_ps(w, mb));
        }
      }
      for (int r = 0; r < 4; ++r)
        p[r] = _mm256_max_ps(p[r], _mm256_max_ps(_mm256_max_ps(a[r], zero), _mm256_max_ps(b[r], zero)));
    }
    for (int r = 0; r < 4; ++r) _mm256_storeu_ps(pooled + 8 * r, p[r]);
  }
  // acc[COUT] += sum_j val[j] W[idx[j]]: only the non-zero inputs, no branches.
  template <int COUT>
  static void sparse_matvec(float* acc, const int32_t* idx, const float* val, int n, const float* w) {
    constexpr int R = COUT / 8;
    __m256 a[R];
    for (int r = 0; r < R; ++r) a[r] = _mm256_loadu_ps(acc + 8 * r);
    for (int j = 0; j < n; ++j) {
      const __m256 v = _mm256_broadcast_ss(val + j);
      const float* row = w + idx[j] * COUT;
      for (int r = 0; r < R; ++r) a[r] = _mm256_fmadd_ps(v, _mm256_loadu_ps(row + 8 * r), a[r]);
    }
    for (int r = 0; r < R; ++r) _mm256_storeu_ps(acc + 8 * r, a[r]);
  }
  // acc[m][32] += in[m * 32 + ci] . w[ci][32] for M consecutive input cells,
  // dense (no zero tests: they mispredict): each weight row serves M cells.
  static constexpr int kDeconvCells = 2;
  template <int M>
  static void deconv_cells(float* acc, const float* in, const float* w) {
    __m256 a[M][4];
    for (int m = 0; m < M; ++m)
      for (int r = 0; r < 4; ++r) a[m][r] = _mm256_loadu_ps(acc + m * 32 + 8 * r);
    for (int ci = 0; ci < 32; ++ci) {
      __m256 wv[4];
      for (int r = 0; r < 4; ++r) {
        wv[r] = _mm256_loadu_ps(w + ci * 32 + 8 * r);
        if constexpr (M > 1) __asm__("" : "+v"(wv[r]));
      }
      for (int m = 0; m < M; ++m) {
        const __m256 v = _mm256_broadcast_ss(in + m * 32 + ci);
        for (int r = 0; r < 4; ++r) a[m][r] = _mm256_fmadd_ps(v, wv[r], a[m][r]);
      }
    }
    for (int m = 0; m < M; ++m)
      for (int r = 0; r < 4; ++r) _mm256_storeu_ps(acc + m * 32 + 8 * r, a[m][r]);
  }
  // sum over 27 taps t and 32 channels of base[off[t] + ci] * w[t][ci]: two
  // sets of accumulators on alternate taps, one horizontal sum at the end.
  static float dot_taps(const float* base, const int32_t* off, const float* w) {
    __m256 a[4], b[4];
    for (int r = 0; r < 4; ++r) a[r] = b[r] = _mm256_setzero_ps();
    int t = 0;
    for (; t + 1 < 27; t += 2) {
      const float* p = base + off[t];
      const float* q = base + off[t + 1];
      for (int r = 0; r < 4; ++r) {
        a[r] = _mm256_fmadd_ps(_mm256_loadu_ps(p + 8 * r), _mm256_loadu_ps(w + t * 32 + 8 * r), a[r]);
        b[r] = _mm256_fmadd_ps(_mm256_loadu_ps(q + 8 * r), _mm256_loadu_ps(w + (t + 1) * 32 + 8 * r), b[r]);
      }
    }
    for (int r = 0; r < 4; ++r)
      a[r] = _mm256_fmadd_ps(_mm256_loadu_ps(base + off[t] + 8 * r), _mm256_loadu_ps(w + t * 32 + 8 * r), a[r]);
    __m256 s = _mm256_add_ps(_mm256_add_ps(_mm256_add_ps(a[0], b[0]), _mm256_add_ps(a[1], b[1])),
                             _mm256_add_ps(_mm256_add_ps(a[2], b[2]), _mm256_add_ps(a[3], b[3])));
    const __m128 h = _mm_add_ps(_mm256_castps256_ps128(s), _mm256_extractf128_ps(s, 1));
    const __m128 p = _mm_add_ps(h, _mm_movehl_ps(h, h));
    return _mm_cvtss_f32(_mm_add_ss(p, _mm_shuffle_ps(p, p, 1)));
  }
  // acc[COUT] += sum over `groups` of 4 inputs x[4g..4g+3] . w[g][co][0..3].
  template <int COUT>
  static void dot_u8s8(int32_t* acc, const uint8_t* x, const int8_t* w, int groups, int stride) {
    constexpr int R = COUT / 8;
    __m256i a[R];
    for (int r = 0; r < R; ++r) a[r] = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(acc + 8 * r));
    for (int g = 0; g < groups; ++g) {
      int32_t four;
      std::memcpy(&four, x + 4 * g, 4);
      const __m256i xb = _mm256_set1_epi32(four);
      const int8_t* wg = w + static_cast<long>(g) * stride;
      for (int r = 0; r < R; ++r)
        a[r] = Dot::dpbusd(a[r], xb, _mm256_loadu_si256(reinterpret_cast<const __m256i*>(wg + 32 * r)));
    }
    for (int r = 0; r < R; ++r) _mm256_storeu_si256(reinterpret_cast<__m256i*>(acc + 8 * r), a[r]);
  }
  // Whether int8 dot products may take inputs up to 255 (no int16 saturation).
  static constexpr bool kUnsaturatedDot = Dot::kUnsaturated;
  // out[k][64] += W . x[k] - bgt for the two inputs k = 0, 1 (one tap's W):
  // half of the outputs at a time, each weight register serving both inputs.
  template <int CIN>
  static void scatter_tap2(int32_t* const* out, const uint8_t* const* x, const int8_t* w, const int32_t* bgt) {
    constexpr int G = CIN / 4;
    for (int half = 0; half < 2; ++half) {
      __m256i a0[4], a1[4];
      for (int r = 0; r < 4; ++r) a0[r] = a1[r] = _mm256_setzero_si256();
      const int8_t* wh = w + half * 128;
      for (int g = 0; g < G; ++g) {
        int32_t f0, f1;
        std::memcpy(&f0, x[0] + 4 * g, 4);
        std::memcpy(&f1, x[1] + 4 * g, 4);
        const __m256i x0 = _mm256_set1_epi32(f0), x1 = _mm256_set1_epi32(f1);
        for (int r = 0; r < 4; ++r) {
          __m256i wv = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(wh + g * 256 + 32 * r));
          __asm__("" : "+v"(wv));  // one load for both inputs
          a0[r] = Dot::dpbusd(a0[r], x0, wv);
          a1[r] = Dot::dpbusd(a1[r], x1, wv);
        }
      }
      for (int r = 0; r < 4; ++r) {
        const __m256i b = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(bgt + half * 32 + 8 * r));
        auto* o0 = reinterpret_cast<__m256i*>(out[0] + half * 32 + 8 * r);
        auto* o1 = reinterpret_cast<__m256i*>(out[1] + half * 32 + 8 * r);
        _mm256_storeu_si256(o0, _mm256_add_epi32(_mm256_loadu_si256(o0), _mm256_sub_epi32(a0[r], b)));
        _mm256_storeu_si256(o1, _mm256_add_epi32(_mm256_loadu_si256(o1), _mm256_sub_epi32(a1[r], b)));
      }
    }
  }
  // acc[k][64] = sum over groups of x[k][4g..4g+3] . w[g][co][0..3]: with VNNI
  // two input rows and half of the outputs at a time.
  static constexpr int kDenseSegments = Dot::kCells;
  template <int NB>
  static void dense_rows(int32_t* acc, const uint8_t* const* x, const int8_t* w, int groups, int stride) {
    if constexpr (NB == 1 || kDenseSegments == 1) {
      for (int k = 0; k < NB; ++k) {
        for (int co = 0; co < 64; ++co) acc[k * 64 + co] = 0;
        dot_u8s8<64>(acc + k * 64, x[k], w, groups, stride);
      }
    } else {
      static_assert(NB == 2);
      for (int half = 0; half < 2; ++half) {
        __m256i a0[4], a1[4];
        for (int r = 0; r < 4; ++r) a0[r] = a1[r] = _mm256_setzero_si256();
        const int8_t* wg = w + half * 128;
        for (int g = 0; g < groups; ++g, wg += stride) {
          int32_t f0, f1;
          std::memcpy(&f0, x[0] + 4 * g, 4);
          std::memcpy(&f1, x[1] + 4 * g, 4);
          const __m256i x0 = _mm256_set1_epi32(f0), x1 = _mm256_set1_epi32(f1);
          for (int r = 0; r < 4; ++r) {
            __m256i wv = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(wg + 32 * r));
            __asm__("" : "+v"(wv));
            a0[r] = Dot::dpbusd(a0[r], x0, wv);
            a1[r] = Dot::dpbusd(a1[r], x1, wv);
          }
        }
        for (int r = 0; r < 4; ++r) {
          _mm256_storeu_si256(reinterpret_cast<__m256i*>(acc + half * 32 + 8 * r), a0[r]);
          _mm256_storeu_si256(reinterpret_cast<__m256i*>(acc + 64 + half * 32 + 8 * r), a1[r]);
        }
      }
    }
  }
  // q = clamp(a * inv + 0.5, 0, 127), truncated: the scalar quantize_u7, 8 at a time.
  static void quantize(const float* a, uint8_t* q, int n, float inv) {
    const __m256 vi = _mm256_set1_ps(inv), half = _mm256_set1_ps(0.5f), lo = _mm256_setzero_ps(),
                 hi = _mm256_set1_ps(127.f);
    int i = 0;
    for (; i + 8 <= n; i += 8) {
      __m256 v = _mm256_add_ps(_mm256_mul_ps(_mm256_loadu_ps(a + i), vi), half);
      v = _mm256_min_ps(_mm256_max_ps(v, lo), hi);
      const __m256i k = _mm256_cvttps_epi32(v);
      const __m128i w16 = _mm_packs_epi32(_mm256_castsi256_si128(k), _mm256_extracti128_si256(k, 1));
      const __m128i b8 = _mm_packus_epi16(w16, w16);
      std::memcpy(q + i, &b8, 8);
    }
    for (; i < n; ++i) q[i] = quantize_u7(a[i], inv);
  }
  static void requantize(const int32_t* acc, const float* m, const float* offset, float* out, int n) {
    const __m256 z = _mm256_setzero_ps();
    for (int i = 0; i < n; i += 8) {
      const __m256 prod = _mm256_mul_ps(_mm256_cvtepi32_ps(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(acc + i))),
                                        _mm256_loadu_ps(m + i));
      _mm256_storeu_ps(out + i, _mm256_max_ps(_mm256_add_ps(prod, _mm256_loadu_ps(offset + i)), z));
    }
  }
  // h[out] += sum over rows r0..r1 of x[r] W[r]: 64 outputs at a time in registers.
  static void rows_axpy(float* h, const float* x, const float* w, int out, int r0, int r1) {
    int o = 0;
    for (; o + 64 <= out; o += 64) {
      __m256 a[8];
      for (int k = 0; k < 8; ++k) a[k] = _mm256_loadu_ps(h + o + 8 * k);
      for (int r = r0; r < r1; ++r) {
        if (x[r] == 0.f) continue;
        const __m256 v = _mm256_broadcast_ss(x + r);
        const float* row = w + static_cast<long>(r) * out + o;
        for (int k = 0; k < 8; ++k) a[k] = _mm256_fmadd_ps(v, _mm256_loadu_ps(row + 8 * k), a[k]);
      }
      for (int k = 0; k < 8; ++k) _mm256_storeu_ps(h + o + 8 * k, a[k]);
    }
    for (; o < out; ++o)
      for (int r = r0; r < r1; ++r) h[o] += x[r] * w[static_cast<long>(r) * out + o];
  }
};

}  // namespace
}  // namespace segmap::kernels::detail
