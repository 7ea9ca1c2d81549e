// Peak fp32 FMA rate of one core with 256-bit vectors (this file alone is
// compiled with -mavx2 -mfma): the yardstick for "fraction of peak".
#include <immintrin.h>

#include <chrono>

double measure_fma256_gmacs() {
  __m256 a[10];
  for (int i = 0; i < 10; ++i) a[i] = _mm256_set1_ps(1.0f + i * 1e-3f);
  const __m256 m = _mm256_set1_ps(0.9999999f), c = _mm256_set1_ps(1e-7f);
  const long iters = 20'000'000;
  const auto t0 = std::chrono::steady_clock::now();
  for (long k = 0; k < iters; ++k)
    for (int i = 0; i < 10; ++i) a[i] = _mm256_fmadd_ps(a[i], m, c);  // 10 independent chains hide the latency
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  float sink = 0;
  for (int i = 0; i < 10; ++i) sink += _mm256_cvtss_f32(a[i]);
  volatile float keep = sink;
  (void)keep;
  return static_cast<double>(iters) * 10 * 8 / s / 1e9;
}
