#include "tools/eval/compare.hpp"

#include <algorithm>
#include <cmath>
#include <unordered_map>

#include "core/description/eigen_features.hpp"

namespace segmap::eval {
namespace {

double quantile(const std::vector<double>& sorted, double q) {
  if (sorted.empty()) return 0.0;
  return sorted[std::min(sorted.size() - 1, static_cast<size_t>(q * double(sorted.size())))];
}

}  // namespace

void add_scan_statistics(const PointCloud& scan, const ScanStatisticsParams& params, ScanStatistics* out) {
  auto& v = out->values;
  size_t finite = 0, ground = 0;
  for (size_t i = 0; i < scan.size(); ++i) {
    const float x = scan.x[i], y = scan.y[i], z = scan.z[i];
    if (!std::isfinite(x) || !std::isfinite(y) || !std::isfinite(z)) continue;
    ++finite;
    ground += z < params.ground_below_z_m;
    if (i % params.point_stride != 0) continue;
    const double horizontal = std::hypot(x, y);
    v["point.range_m"].push_back(std::sqrt(horizontal * horizontal + double(z) * z));
    v["point.elevation_deg"].push_back(std::atan2(double(z), horizontal) * 180.0 / M_PI);
    v["point.intensity"].push_back(scan.intensity.empty() ? 0.0 : scan.intensity[i]);
  }
  v["scan.points"].push_back(double(finite));
  v["scan.returned_share"].push_back(double(finite) / params.full_turn_returns);
  v["scan.ground_share"].push_back(finite ? double(ground) / double(finite) : 0.0);

  FrontEnd fe(params.front_end);
  fe.process(scan, StampedPose{});
  // Points per voxel of the local map, to give each segment its point count.
  std::unordered_map<uint64_t, uint32_t> per_voxel;
  const PointCloud& pts = fe.filtered();
  for (size_t i = 0; i < pts.size(); ++i) ++per_voxel[DynamicVoxelGrid::key_of(fe.local_map().cell_of(pts.point(i)))];
  size_t segments = 0;
  const auto& names = eigen_feature_names();
  for (const auto& [id, seg] : fe.history().segments()) {
    if (seg.merged_into != kNoId || seg.views.empty()) continue;
    const SegmentView& view = seg.views.back();
    if (view.points.empty()) continue;
    ++segments;
    double points = 0;
    for (const auto& p : view.points) {
      const auto it = per_voxel.find(DynamicVoxelGrid::key_of(fe.local_map().cell_of(p)));
      points += it == per_voxel.end() ? 0.0 : double(it->second);
    }
    const double voxels = double(view.points.size());
    v["segment.voxels"].push_back(voxels);
    v["segment.points"].push_back(points);
    v["segment.points_per_voxel"].push_back(points / voxels);
    v["segment.extent_major_m"].push_back(view.alignment.scale.x());
    v["segment.extent_minor_m"].push_back(view.alignment.scale.y());
    v["segment.extent_height_m"].push_back(view.alignment.scale.z());
    v["segment.grid_occupancy"].push_back(double(view.occupied_voxels) / double(kernels::kGridVoxels));
    v["segment.range_m"].push_back(double(view.centroid.head<2>().norm()));
    for (size_t k = 0; k < names.size(); ++k) v[std::string("segment.eigen.") + names[k]].push_back(view.eigen[k]);
  }
  v["scan.segments"].push_back(double(segments));
}

double ks_distance(std::vector<double> a, std::vector<double> b) {
  if (a.empty() || b.empty()) return 0.0;
  std::sort(a.begin(), a.end());
  std::sort(b.begin(), b.end());
  double d = 0;
  size_t i = 0, j = 0;
  // Walk both sorted samples; after every distinct value compare the two empirical CDFs.
  while (i < a.size() || j < b.size()) {
    const double x = j >= b.size() || (i < a.size() && a[i] <= b[j]) ? a[i] : b[j];
    while (i < a.size() && a[i] <= x) ++i;
    while (j < b.size() && b[j] <= x) ++j;
    d = std::max(d, std::abs(double(i) / double(a.size()) - double(j) / double(b.size())));
  }
  return d;
}

std::vector<StatisticComparison> compare_statistics(const ScanStatistics& a, const ScanStatistics& b, int bins) {
  std::vector<StatisticComparison> out;
  for (const auto& [name, va] : a.values) {
    const auto it = b.values.find(name);
    if (it == b.values.end()) continue;
    std::vector<double> sa = va, sb = it->second;
    std::sort(sa.begin(), sa.end());
    std::sort(sb.begin(), sb.end());
    StatisticComparison c;
    c.name = name;
    c.count_a = sa.size();
    c.count_b = sb.size();
    c.median_a = quantile(sa, 0.5);
    c.median_b = quantile(sb, 0.5);
    c.p10_a = quantile(sa, 0.1);
    c.p10_b = quantile(sb, 0.1);
    c.p90_a = quantile(sa, 0.9);
    c.p90_b = quantile(sb, 0.9);
    c.ks = ks_distance(sa, sb);
    // Common edges over both sets' 1st to 99th percentiles: a few far values do not flatten the rest.
    const double lo = std::min(quantile(sa, 0.01), quantile(sb, 0.01));
    double hi = std::max(quantile(sa, 0.99), quantile(sb, 0.99));
    if (!(hi > lo)) hi = lo + 1.0;
    for (int k = 0; k <= bins; ++k) c.edges.push_back(lo + (hi - lo) * double(k) / bins);
    auto histogram = [&](const std::vector<double>& s) {
      std::vector<double> h(bins, 0.0);
      for (double x : s) h[std::clamp(static_cast<int>((x - lo) / (hi - lo) * bins), 0, bins - 1)] += 1.0 / double(s.size());
      return h;
    };
    c.hist_a = histogram(sa);
    c.hist_b = histogram(sb);
    out.push_back(std::move(c));
  }
  return out;
}

}  // namespace segmap::eval
