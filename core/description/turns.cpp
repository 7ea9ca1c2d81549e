#include "core/description/turns.hpp"

#include <algorithm>
#include <cmath>

#include "core/description/preprocess.hpp"

namespace segmap {

float turn_angle(int k, int turns) { return static_cast<float>(2.0 * M_PI * k / turns); }

void append_turned_grids(const std::vector<Eigen::Vector3f>& points, int turns,
                         std::vector<kernels::SegmentGrid>* out) {
  for (int k = 1; k < turns; ++k) {
    out->emplace_back();
    preprocess_segment(points, &out->back(), turn_angle(k, turns));
  }
}

void describe_turn_mean(const kernels::Network& net, kernels::Isa isa, kernels::Precision precision,
                        const kernels::SegmentGrid* grids, const kernels::SegmentGrid* turned, int views, int turns,
                        float* out, kernels::Workspace* ws, float* aligned) {
  net.describe(isa, precision, grids, views, out, ws);
  const size_t D = static_cast<size_t>(net.descriptor_size());
  if (aligned) std::copy(out, out + static_cast<size_t>(views) * D, aligned);
  if (turns <= 1 || views == 0) return;
  const size_t per_view = static_cast<size_t>(turns - 1);
  std::vector<float> extra(static_cast<size_t>(views) * per_view * D);
  net.describe(isa, precision, turned, static_cast<int>(views * per_view), extra.data(), ws);
  const float inv = 1.f / static_cast<float>(turns);
  for (size_t i = 0; i < static_cast<size_t>(views); ++i) {
    float* d = out + i * D;
    for (size_t k = 0; k < per_view; ++k) {
      const float* e = extra.data() + (i * per_view + k) * D;
      for (size_t j = 0; j < D; ++j) d[j] += e[j];
    }
    for (size_t j = 0; j < D; ++j) d[j] *= inv;
  }
}

}  // namespace segmap
