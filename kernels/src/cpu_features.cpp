#include "segmap/kernels/cpu_features.hpp"

#include <cpuid.h>

#include <cstdint>
#include <cstring>

namespace segmap::kernels {
namespace {

uint64_t xgetbv0() {
  uint32_t lo = 0, hi = 0;
  __asm__ volatile("xgetbv" : "=a"(lo), "=d"(hi) : "c"(0));
  return (static_cast<uint64_t>(hi) << 32) | lo;
}

}  // namespace

CpuFeatures detect_cpu_features() {
  CpuFeatures f;
  unsigned a = 0, b = 0, c = 0, d = 0;
  if (!__get_cpuid(1, &a, &b, &c, &d)) return f;
  const bool osxsave = c & (1u << 27);
  const bool fma = c & (1u << 12);
  const uint64_t xcr0 = osxsave ? xgetbv0() : 0;
  const bool os_avx = (xcr0 & 0x6) == 0x6;            // XMM and YMM state
  const bool os_avx512 = (xcr0 & 0xE6) == 0xE6;       // plus opmask and ZMM state
  unsigned a7 = 0, b7 = 0, c7 = 0, d7 = 0;
  __cpuid_count(7, 0, a7, b7, c7, d7);
  unsigned a71 = 0, b71 = 0, c71 = 0, d71 = 0;
  __cpuid_count(7, 1, a71, b71, c71, d71);
  f.fma = fma && os_avx;
  f.avx2 = os_avx && (b7 & (1u << 5));
  f.avx_vnni = os_avx && (a71 & (1u << 4));
  f.avx512f = os_avx512 && (b7 & (1u << 16));
  f.avx512bw = os_avx512 && (b7 & (1u << 30));
  f.avx512vl = os_avx512 && (b7 & (1u << 31));
  f.avx512_vnni = os_avx512 && (c7 & (1u << 11));

  unsigned max_ext = __get_cpuid_max(0x80000000, nullptr);
  if (max_ext >= 0x80000004) {
    char brand[49] = {};
    for (unsigned i = 0; i < 3; ++i) {
      unsigned r[4];
      __get_cpuid(0x80000002 + i, &r[0], &r[1], &r[2], &r[3]);
      std::memcpy(brand + 16 * i, r, 16);
    }
    f.brand = brand;
    const size_t first = f.brand.find_first_not_of(' ');
    f.brand = first == std::string::npos ? "" : f.brand.substr(first);
    while (!f.brand.empty() && (f.brand.back() == ' ' || f.brand.back() == '\0')) f.brand.pop_back();
  }
  return f;
}

}  // namespace segmap::kernels
