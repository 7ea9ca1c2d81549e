// The AVX-VNNI path (compiled with -mavx2 -mfma -mavxvnni): the AVX2 kernels
// with 256-bit vpdpbusd for the int8 dot products.
#include "avx2_ops.hpp"

namespace segmap::kernels::detail {
namespace {

struct VnniDot {
  static constexpr int kCells = 2;
  static constexpr bool kUnsaturated = true;  // vpdpbusd sums into int32
  static __m256i dpbusd(__m256i acc, __m256i u8, __m256i s8) { return _mm256_dpbusd_avx_epi32(acc, u8, s8); }
};

}  // namespace

PathKernels avx2vnni_kernels() { return make_kernels<Avx2Ops<VnniDot>>(); }

}  // namespace segmap::kernels::detail
