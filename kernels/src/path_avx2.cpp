// The AVX2 + FMA path (this file alone is compiled with -mavx2 -mfma): the
// shared algorithm with register-blocked inner kernels; int8 dot products by
// vpmaddubsw (u7 x s8 pairs, no saturation) + vpmaddwd.
#include "avx2_ops.hpp"

namespace segmap::kernels::detail {
namespace {

struct MaddubsDot {
  static constexpr int kCells = 1;
  static constexpr bool kUnsaturated = false;  // vpmaddubsw saturates int16 pair sums
  static __m256i dpbusd(__m256i acc, __m256i u8, __m256i s8) {
    const __m256i pairs = _mm256_maddubs_epi16(u8, s8);
    return _mm256_add_epi32(acc, _mm256_madd_epi16(pairs, _mm256_set1_epi16(1)));
  }
};

}  // namespace

PathKernels avx2_kernels() { return make_kernels<Avx2Ops<MaddubsDot>>(); }

}  // namespace segmap::kernels::detail
