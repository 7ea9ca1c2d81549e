// The descriptor's standardisation from training views (model.hpp,
// Model::descriptor_mean / descriptor_scale), folded into its consumers.
#include <algorithm>
#include <cmath>

#include "segmap/kernels/inference.hpp"

namespace segmap::kernels {
namespace {

// `l` read z1 = s * z2 + m; make it read z2.
void fold_into(DenseLayer* l, const std::vector<double>& m, const std::vector<double>& s) {
  for (int i = 0; i < l->in; ++i)
    for (int o = 0; o < l->out; ++o) {
      float& w = l->w[static_cast<size_t>(i) * l->out + o];
      l->b[o] += static_cast<float>(m[i] * w);
      w = static_cast<float>(s[i] * w);
    }
}

}  // namespace

void descriptor_moments(const float* d, size_t n, int dim, std::vector<double>* mean, std::vector<double>* spread) {
  mean->assign(dim, 0.0);
  spread->assign(dim, 0.0);
  if (n == 0) return;
  for (size_t i = 0; i < n; ++i)
    for (int k = 0; k < dim; ++k) (*mean)[k] += d[i * dim + k];
  for (auto& v : *mean) v /= double(n);
  for (size_t i = 0; i < n; ++i)
    for (int k = 0; k < dim; ++k) (*spread)[k] += (d[i * dim + k] - (*mean)[k]) * (d[i * dim + k] - (*mean)[k]);
  for (auto& v : *spread) v = std::sqrt(v / double(n));
}

bool standardize_descriptor(Model* m, const std::vector<SegmentGrid>& views, std::string* error) {
  const int D = m->descriptor_size;
  if (views.size() < 2) {
    *error = "standardising the descriptor needs at least 2 views, got " + std::to_string(views.size());
    return false;
  }
  Isa isa = Isa::kScalar;
  std::string why;
  if (!select_isa(&isa, &why)) isa = Isa::kScalar;
  std::vector<float> d(views.size() * static_cast<size_t>(D));
  {
    const Network net(*m);
    Workspace ws(net, 32);
    net.describe(isa, Precision::kFp32, views.data(), static_cast<int>(views.size()), d.data(), &ws);
  }
  // The current descriptor's mean and spread (of an already standardised model: ~0 and ~1).
  std::vector<double> mean, spread;
  descriptor_moments(d.data(), views.size(), D, &mean, &spread);
  double mean_spread = 0;
  for (double v : spread) mean_spread += v / D;
  // A value that (almost) never moves on the training views must not be
  // blown up by its spread: it gets at least a hundredth of the typical one.
  const double floor = mean_spread > 0 ? 1e-2 * mean_spread : 1.0;
  for (auto& v : spread) v = std::max(v, floor);
  fold_into(&m->sem1, mean, spread);
  fold_into(&m->dec_dense, mean, spread);
  if (m->descriptor_mean.empty()) {
    m->descriptor_mean.assign(D, 0.f);
    m->descriptor_scale.assign(D, 1.f);
  }
  // (r - m1) / s1 standardised again by (m2, s2) = (r - (m1 + s1 m2)) / (s1 s2).
  for (int k = 0; k < D; ++k) {
    m->descriptor_mean[k] += static_cast<float>(m->descriptor_scale[k] * mean[k]);
    m->descriptor_scale[k] = static_cast<float>(m->descriptor_scale[k] * spread[k]);
  }
  return true;
}

}  // namespace segmap::kernels
