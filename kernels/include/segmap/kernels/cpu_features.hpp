#pragma once
// What the running CPU can execute, read once from cpuid (and XGETBV, so that
// an OS that does not save AVX state is not mistaken for an AVX machine).
// Inference picks its kernels from this at run time.
#include <string>

namespace segmap::kernels {

struct CpuFeatures {
  bool avx2 = false;
  bool fma = false;
  bool avx_vnni = false;     // 256-bit vpdpbusd
  bool avx512f = false;
  bool avx512bw = false;
  bool avx512vl = false;
  bool avx512_vnni = false;
  std::string brand;         // e.g. "AMD EPYC 9R45"
};

CpuFeatures detect_cpu_features();

}  // namespace segmap::kernels
