// The descriptor's standardisation from training views (model.hpp,
// Model::descriptor_mean / descriptor_scale), folded into its consumers.
#include <algorithm>
#include <cmath>
#include <map>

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

size_t within_class_spread(const float* d, const int* classes, size_t n, int dim, std::vector<double>* spread) {
  spread->assign(dim, 0.0);
  std::map<int, std::pair<size_t, std::vector<double>>> by;  // class -> rows, sum of its rows
  for (size_t i = 0; i < n; ++i) {
    if (classes[i] < 0) continue;
    auto& [rows, sum] = by[classes[i]];
    if (sum.empty()) sum.assign(dim, 0.0);
    ++rows;
    for (int k = 0; k < dim; ++k) sum[k] += d[i * dim + k];
  }
  size_t dof = 0;
  for (const auto& [c, entry] : by) dof += entry.first - 1;
  if (dof == 0) return 0;
  for (size_t i = 0; i < n; ++i) {
    if (classes[i] < 0) continue;
    const auto& [rows, sum] = by.at(classes[i]);
    if (rows < 2) continue;
    for (int k = 0; k < dim; ++k) {
      const double r = d[i * dim + k] - sum[k] / double(rows);
      (*spread)[k] += r * r;
    }
  }
  for (auto& v : *spread) v = std::sqrt(v / double(dof));
  return dof;
}

bool standardize_descriptor(Model* m, const std::vector<SegmentGrid>& views, const std::vector<int>& classes,
                            std::string* error) {
  const int D = m->descriptor_size;
  if (views.size() < 2) {
    *error = "standardising the descriptor needs at least 2 views, got " + std::to_string(views.size());
    return false;
  }
  if (!classes.empty() && classes.size() != views.size()) {
    *error = "standardising the descriptor within classes needs one class per view: " + std::to_string(views.size()) +
             " views, " + std::to_string(classes.size()) + " classes";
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
  // The current descriptor's mean and spread (of a model already standardised
  // the same way: ~0 and ~1).
  std::vector<double> mean, spread;
  descriptor_moments(d.data(), views.size(), D, &mean, &spread);
  if (!classes.empty() && within_class_spread(d.data(), classes.data(), views.size(), D, &spread) == 0) {
    *error = "standardising the descriptor within classes needs a class with at least 2 of the " +
             std::to_string(views.size()) + " views";
    return false;
  }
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
