#pragma once
// The int8 arithmetic that every int8 implementation (reference and paths)
// must do identically: 7-bit activation quantisation and requantisation.
// Internal linkage: each translation unit, ISA-flagged or not, has its own copy.
#include <cstdint>

namespace segmap::kernels::detail {
namespace {

// a >= 0 (post-ReLU) to [0, 127]: round half up, clamp.
inline uint8_t quantize_u7(float a, float inv_scale) {
  float q = a * inv_scale + 0.5f;
  q = q < 0.f ? 0.f : (q > 127.f ? 127.f : q);
  return static_cast<uint8_t>(static_cast<int>(q));
}

// ReLU(acc * multiplier + offset), multiply then add (never fused).
inline float requantize_relu(int32_t acc, float multiplier, float offset) {
  const float prod = static_cast<float>(acc) * multiplier;
  const float v = prod + offset;
  return v > 0.f ? v : 0.f;
}

}  // namespace
}  // namespace segmap::kernels::detail
