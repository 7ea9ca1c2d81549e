#include "tools/eval/eval.hpp"

#include <algorithm>
#include <cmath>
#include <map>
#include <random>
#include <tuple>

#include "core/description/eigen_features.hpp"
#include "core/description/preprocess.hpp"
#include "core/description/turns.hpp"
#include "tools/dataset/point_index.hpp"

namespace segmap::eval {

float l2(const float* a, const float* b, int n) {
  float s = 0.f;
  for (int i = 0; i < n; ++i) {
    const float d = a[i] - b[i];
    s += d * d;
  }
  return std::sqrt(s);
}

Inputs network_inputs(const dataset::Dataset& d) {
  Inputs in;
  in.grids.resize(d.observations.size());
  in.alignments.resize(d.observations.size());
  for (size_t i = 0; i < d.observations.size(); ++i)
    in.alignments[i] = preprocess_segment(d.observations[i].points, &in.grids[i]);
  return in;
}

Descriptors describe(const kernels::Network& net, kernels::Precision precision, const Inputs& in) {
  return describe(net, precision, in, dataset::Dataset{}, 1);
}

Descriptors describe(const kernels::Network& net, kernels::Precision precision, const Inputs& in,
                     const dataset::Dataset& d, int turns) {
  kernels::Isa isa = kernels::Isa::kScalar;
  std::string why;
  if (!kernels::select_isa(&isa, &why)) isa = kernels::Isa::kScalar;
  kernels::Workspace ws(net, 32);
  Descriptors out;
  out.dim = net.descriptor_size();
  out.values.resize(in.grids.size() * static_cast<size_t>(out.dim));
  if (turns <= 1) {
    net.describe(isa, precision, in.grids.data(), static_cast<int>(in.grids.size()), out.values.data(), &ws);
    return out;
  }
  // The turned grids a chunk of views at a time: all of them at once would
  // take turns-1 times the inputs' memory (16 kB a grid).
  constexpr size_t kChunk = 256;
  std::vector<kernels::SegmentGrid> turned;
  for (size_t start = 0; start < in.grids.size(); start += kChunk) {
    const size_t n = std::min(kChunk, in.grids.size() - start);
    turned.clear();
    for (size_t i = start; i < start + n; ++i) append_turned_grids(d.observations[i].points, turns, &turned);
    describe_turn_mean(net, isa, precision, in.grids.data() + start, turned.data(), static_cast<int>(n), turns,
                       out.values.data() + start * static_cast<size_t>(out.dim), &ws);
  }
  return out;
}

Descriptors eigen_descriptors(const dataset::Dataset& d) {
  Descriptors out;
  out.dim = kEigenFeatureCount;
  for (const auto& o : d.observations) {
    const EigenFeatures f = eigen_features(o.points);
    out.values.insert(out.values.end(), f.begin(), f.end());
  }
  return out;
}

Descriptors standardized(Descriptors d) {
  const size_t n = d.values.size() / static_cast<size_t>(std::max(1, d.dim));
  std::vector<double> mean, spread;
  kernels::descriptor_moments(d.values.data(), n, d.dim, &mean, &spread);
  for (int k = 0; k < d.dim; ++k) {
    // A value that never moves (its spread only float rounding) becomes 0.
    const bool moves = spread[k] > 1e-6 * std::max(1.0, std::abs(mean[k]));
    for (size_t i = 0; i < n; ++i)
      d.values[i * d.dim + k] = static_cast<float>(moves ? (d.values[i * d.dim + k] - mean[k]) / spread[k] : 0.0);
  }
  return d;
}

Descriptors scaled_within_classes(Descriptors d, const Descriptors& training, const std::vector<int>& classes) {
  std::vector<double> spread;
  kernels::within_class_spread(training.values.data(), classes.data(), classes.size(), training.dim, &spread);
  for (size_t i = 0; i < d.values.size(); ++i)
    if (const double s = spread[i % static_cast<size_t>(d.dim)]; s > 0) d.values[i] = static_cast<float>(d.values[i] / s);
  return d;
}

void roc_curve(std::vector<float> pos, std::vector<float> neg, int points, std::vector<double>* fpr,
               std::vector<double>* tpr) {
  fpr->clear();
  tpr->clear();
  if (pos.empty() || neg.empty()) return;
  // Thresholds at quantiles of both samples (the negatives' squared, where the low false-positive rates are).
  std::sort(pos.begin(), pos.end());
  std::sort(neg.begin(), neg.end());
  std::vector<float> thresholds;
  for (int k = 0; k <= points; ++k) {
    const double q = double(k) / points;
    thresholds.push_back(pos[std::min(pos.size() - 1, size_t(q * double(pos.size())))]);
    thresholds.push_back(neg[std::min(neg.size() - 1, size_t(q * q * double(neg.size())))]);
  }
  std::sort(thresholds.begin(), thresholds.end());
  fpr->push_back(0);
  tpr->push_back(0);
  for (float t : thresholds) {
    tpr->push_back(double(std::upper_bound(pos.begin(), pos.end(), t) - pos.begin()) / double(pos.size()));
    fpr->push_back(double(std::upper_bound(neg.begin(), neg.end(), t) - neg.begin()) / double(neg.size()));
  }
  fpr->push_back(1);
  tpr->push_back(1);
}

double auc_of(std::vector<float> pos, const std::vector<float>& neg) {
  if (pos.empty() || neg.empty()) return 0.0;
  std::sort(pos.begin(), pos.end());
  double sum = 0;
  for (float n : neg) {
    const auto lo = std::lower_bound(pos.begin(), pos.end(), n);
    const auto hi = std::upper_bound(lo, pos.end(), n);
    sum += double(lo - pos.begin()) + 0.5 * double(hi - lo);
  }
  return sum / (double(pos.size()) * double(neg.size()));
}

Roc roc(const dataset::Dataset& d, const Descriptors& desc, const dataset::SequencePairs& correspondences,
        const RocParams& params) {
  const auto seqs = dataset::sequence_ranges(d);
  std::vector<float> pos;
  std::vector<std::vector<float>> quarter(4);
  const auto completeness = [&](size_t s, size_t i) {
    return double(d.observations[i].points.size()) / double(d.observations[seqs[s].second - 1].points.size());
  };
  for (auto [a, b] : correspondences)
    for (size_t i = seqs[a].first; i < seqs[a].second; ++i)
      for (size_t j = seqs[b].first; j < seqs[b].second; ++j) {
        pos.push_back(l2(desc.row(i), desc.row(j), desc.dim));
        const double c = std::min(completeness(a, i), completeness(b, j));
        quarter[std::clamp(static_cast<int>(std::ceil(4 * c)) - 1, 0, 3)].push_back(pos.back());
      }
  Roc r;
  r.positives = pos.size();
  for (const auto& q : quarter) r.quarter_positives.push_back(q.size());
  if (pos.empty() || d.observations.size() < 2) return r;
  // Negatives streamed (there are 1000 per positive), drawn the same way for every descriptor.
  std::mt19937_64 rng(params.seed);
  std::uniform_int_distribution<size_t> pick(0, d.observations.size() - 1);
  const double min_d2 = params.min_negative_distance_m * params.min_negative_distance_m;
  const size_t wanted = pos.size() * params.negatives_per_positive;
  std::vector<float> neg;
  neg.reserve(wanted);
  for (size_t tries = 0; neg.size() < wanted && tries < 50 * wanted; ++tries) {
    const size_t i = pick(rng), j = pick(rng);
    if ((d.observations[i].centroid - d.observations[j].centroid).squaredNorm() <= min_d2) continue;
    neg.push_back(l2(desc.row(i), desc.row(j), desc.dim));
  }
  r.negatives = neg.size();
  r.auc = auc_of(pos, neg);
  for (const auto& q : quarter) r.quarter_auc.push_back(auc_of(q, neg));
  roc_curve(std::move(pos), std::move(neg), params.curve_points, &r.fpr, &r.tpr);
  return r;
}

std::vector<RankSample> neighbours_needed(const dataset::Dataset& d, const Descriptors& desc,
                                          const dataset::SequencePairs& correspondences) {
  const auto seqs = dataset::sequence_ranges(d);
  std::map<size_t, std::vector<size_t>> partners;
  for (auto [a, b] : correspondences) {
    partners[a].push_back(b);
    partners[b].push_back(a);
  }
  std::vector<RankSample> out;
  std::vector<std::pair<float, size_t>> order(seqs.size());
  for (const auto& [s, targets] : partners) {
    for (size_t i = seqs[s].first; i < seqs[s].second; ++i) {
      for (size_t r = 0; r < seqs.size(); ++r) order[r] = {l2(desc.row(i), desc.row(seqs[r].second - 1), desc.dim), r};
      std::sort(order.begin(), order.end());
      size_t rank = 0;
      for (const auto& [dist, r] : order) {
        if (r == s) continue;  // its own sequence's last view is not a neighbour to count
        ++rank;
        if (std::find(targets.begin(), targets.end(), r) != targets.end()) break;
      }
      const double last = double(d.observations[seqs[s].second - 1].points.size());
      out.push_back({double(d.observations[i].points.size()) / last, rank});
    }
  }
  return out;
}

ReconstructionMatch reconstruction_match(const std::vector<Eigen::Vector3f>& original,
                                         const std::vector<Eigen::Vector3f>& decoded, float radius) {
  if (original.empty() || decoded.empty()) return {};
  const dataset::PointIndex oi(original, radius), di(decoded, radius);
  return {di.fraction_within(original, radius), oi.fraction_within(decoded, radius)};
}

double reconstruction_score(const std::vector<Eigen::Vector3f>& original, const std::vector<Eigen::Vector3f>& decoded,
                            float radius) {
  return reconstruction_match(original, decoded, radius).score();
}

dataset::Dataset track_segments(const std::vector<PointCloud>& scans, const FrontEndParams& params, double max_step_m) {
  dataset::Dataset d;
  std::vector<size_t> previous;  // observation indices of the previous scan
  uint32_t tracks = 0;
  for (size_t k = 0; k < scans.size(); ++k) {
    d.sources.push_back("scan " + std::to_string(k));
    FrontEnd fe(params);
    const FrameResult& r = fe.process(scans[k], StampedPose{0.1 * double(k), Eigen::Isometry3d::Identity()});
    std::vector<size_t> current;
    for (const DescribedView& v : r.described) {
      const Segment* seg = fe.history().find(v.id);
      if (seg == nullptr || seg->views.empty()) continue;
      dataset::Observation o;
      o.sequence = static_cast<uint32_t>(d.observations.size());
      o.run = static_cast<uint16_t>(k);
      o.time = 0.1 * double(k);
      o.centroid = seg->views.back().centroid;
      o.points = seg->views.back().points;
      current.push_back(d.observations.size());
      d.observations.push_back(std::move(o));
    }
    // Greedy one-to-one association, nearest pairs first.
    std::vector<std::tuple<float, size_t, size_t>> pairs;
    for (size_t c : current)
      for (size_t p : previous) {
        const auto &a = d.observations[c], &b = d.observations[p];
        const float dist = (a.centroid - b.centroid).norm();
        const double ratio = double(a.points.size()) / double(b.points.size());
        if (dist < max_step_m && ratio < 1.6 && ratio > 1 / 1.6) pairs.emplace_back(dist, c, p);
      }
    std::sort(pairs.begin(), pairs.end());
    std::map<size_t, bool> used_prev;
    for (auto [dist, c, p] : pairs) {
      if (d.observations[c].object != 0 || used_prev[p]) continue;
      used_prev[p] = true;
      d.observations[c].object = d.observations[p].object;
    }
    for (size_t c : current)
      if (d.observations[c].object == 0) d.observations[c].object = ++tracks;
    previous = std::move(current);
  }
  return d;
}

dataset::Dataset track_segments_with_odometry(const std::vector<PointCloud>& scans, const FrontEndParams& params,
                                              const IcpOdometryParams& icp_params) {
  dataset::Dataset d;
  IcpOdometry icp(icp_params);
  FrontEnd fe(params);
  std::map<SegmentId, uint32_t> track;
  for (size_t k = 0; k < scans.size(); ++k) {
    d.sources.push_back("scan " + std::to_string(k));
    const StampedPose pose{0.1 * double(k), icp.register_frame(scans[k]).pose};
    const FrameResult& r = fe.process(scans[k], pose);
    for (const DescribedView& v : r.described) {
      const Segment* seg = fe.history().find(v.id);
      if (seg == nullptr || v.view_index >= seg->views.size()) continue;
      dataset::Observation o;
      o.sequence = static_cast<uint32_t>(d.observations.size());
      o.object = track.try_emplace(v.id, static_cast<uint32_t>(track.size() + 1)).first->second;
      o.run = static_cast<uint16_t>(k);
      o.time = pose.time;
      o.centroid = seg->views[v.view_index].centroid;
      o.points = seg->views[v.view_index].points;
      d.observations.push_back(std::move(o));
    }
  }
  return d;
}

TrackRanks track_ranks(const dataset::Dataset& d, const Descriptors& desc) {
  std::map<uint32_t, size_t> size;
  for (const auto& o : d.observations) ++size[o.object];
  std::vector<size_t> ranks;
  std::map<uint32_t, bool> counted;
  for (size_t i = 0; i < d.observations.size(); ++i) {
    const auto& o = d.observations[i];
    if (size[o.object] < 2) continue;
    float best_same = INFINITY;
    for (size_t j = 0; j < d.observations.size(); ++j)
      if (d.observations[j].object == o.object && d.observations[j].run != o.run)
        best_same = std::min(best_same, l2(desc.row(i), desc.row(j), desc.dim));
    size_t closer = 0;
    for (size_t j = 0; j < d.observations.size(); ++j)
      if (d.observations[j].object != o.object && d.observations[j].run != o.run)
        closer += l2(desc.row(i), desc.row(j), desc.dim) < best_same;
    ranks.push_back(closer + 1);
    counted[o.object] = true;
  }
  TrackRanks t;
  t.tracks = counted.size();
  t.views = ranks.size();
  if (ranks.empty()) return t;
  for (size_t r : ranks) {
    t.top1 += r == 1;
    t.top5 += r <= 5;
    t.mean_reciprocal_rank += 1.0 / double(r);
  }
  t.top1 /= double(ranks.size());
  t.top5 /= double(ranks.size());
  t.mean_reciprocal_rank /= double(ranks.size());
  std::nth_element(ranks.begin(), ranks.begin() + ranks.size() / 2, ranks.end());
  t.median_rank = double(ranks[ranks.size() / 2]);
  return t;
}

}  // namespace segmap::eval
