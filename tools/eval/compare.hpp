#pragma once
// How simulated scans differ from real ones: statistics of the points, of the
// scans and of the segments the front end makes of each scan alone, gathered
// for two sets of scans and compared statistic by statistic, so that a change
// to the simulator shows whether it moved its scans towards the real ones.
#include <map>
#include <string>
#include <vector>

#include "core/common/point_cloud.hpp"
#include "core/pipeline/front_end.hpp"

namespace segmap::eval {

// One statistic's values over a set of scans: per point (range, elevation,
// intensity), per scan (points, share of a full HDL-64E turn returned, ground
// share, segments) or per segment (voxels, points, points per voxel, aligned
// extents, share of the 32x32x16 grid occupied, the 7 eigen features).
struct ScanStatistics {
  std::map<std::string, std::vector<double>> values;  // "point.range_m", "scan.points", "segment.voxels", ...
};

struct ScanStatisticsParams {
  FrontEndParams front_end;          // segments: each scan alone at the identity (decimation as given)
  double full_turn_returns = 64.0 * 2083.0;  // an HDL-64E turn at 10 Hz (0.1728 deg azimuth steps)
  double ground_below_z_m = -1.0;    // sensor frame: the ground of a sensor 1.73 m above the road
  size_t point_stride = 7;           // per-point statistics from every k-th point (they are many)
};

// Adds one scan's statistics (its non-finite points skipped).
void add_scan_statistics(const PointCloud& scan, const ScanStatisticsParams& params, ScanStatistics* out);

// One statistic of two sets side by side. `ks` is the two-sample
// Kolmogorov-Smirnov distance (the largest gap between the two empirical
// distributions: 0 alike, 1 apart); `bins` a histogram of each over common
// edges (fractions of each set), for plots.
struct StatisticComparison {
  std::string name;
  size_t count_a = 0, count_b = 0;
  double median_a = 0, median_b = 0, p10_a = 0, p10_b = 0, p90_a = 0, p90_b = 0;
  double ks = 0;
  std::vector<double> edges;           // bins + 1 edges
  std::vector<double> hist_a, hist_b;  // per bin, fractions
};
std::vector<StatisticComparison> compare_statistics(const ScanStatistics& a, const ScanStatistics& b, int bins = 30);

// The two-sample Kolmogorov-Smirnov distance of two samples (0 when either is empty).
double ks_distance(std::vector<double> a, std::vector<double> b);

}  // namespace segmap::eval
