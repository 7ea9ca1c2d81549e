// segmap compare-scans: how one set of scans (the simulator's) differs from
// another (real ones of the same places), statistic by statistic.
#include <cstdio>
#include <filesystem>

#include "core/common/files.hpp"
#include "core/common/json.hpp"
#include "core/config/config.hpp"
#include "core/io/scan_source.hpp"
#include "tools/eval/compare.hpp"
#include "tools/segmap/cli.hpp"
#include "tools/segmap/plot.hpp"

namespace segmap::cli {
namespace {

Result<eval::ScanStatistics> statistics_of(const std::string& input, const eval::ScanStatisticsParams& params) {
  auto src = io::open_scan_source({input});
  if (!src) return Error{src.error()};
  eval::ScanStatistics s;
  for (const auto& f : src->files) {
    auto scan = io::load_scan(f);
    if (!scan) return Error{scan.error()};
    eval::add_scan_statistics(*scan, params, &s);
  }
  return s;
}

// One PNG: a histogram per statistic, both sets over common bins. The data file is removed once drawn.
int plot(const std::string& dir, const std::string& name_a, const std::string& name_b,
         const std::vector<eval::StatisticComparison>& stats) {
  const int columns = 5, rows = (static_cast<int>(stats.size()) + columns - 1) / columns;
  std::string dat;
  for (size_t k = 0; k < stats.size(); ++k) {
    const auto& c = stats[k];
    for (size_t b = 0; b + 1 < c.edges.size(); ++b)
      dat += std::to_string(0.5 * (c.edges[b] + c.edges[b + 1])) + " " + std::to_string(c.hist_a[b]) + " " +
             std::to_string(c.hist_b[b]) + "\n";
    dat += "\n\n";  // a gnuplot index per statistic
  }
  const std::string data = dir + "/compare.dat", script = dir + "/compare.gp";
  if (auto s = write_file_atomically(data, dat, false); !s) {
    std::fprintf(stderr, "segmap compare-scans: %s\n", s.error().c_str());
    return 1;
  }
  std::string gp = "set terminal png size " + std::to_string(columns * 360) + "," + std::to_string(rows * 280) +
                   " noenhanced font ',9'\nset output '" + dir + "/compare.png'\nset multiplot layout " +
                   std::to_string(rows) + "," + std::to_string(columns) + "\nset style fill transparent solid 0.4\n"
                   "set key top right\nset yrange [0:*]\n";
  for (size_t k = 0; k < stats.size(); ++k) {
    char title[200];
    std::snprintf(title, sizeof title, "%s (KS %.2f)", stats[k].name.c_str(), stats[k].ks);
    gp += std::string("set title '") + title + "'\nplot '" + data + "' index " + std::to_string(k) +
          " using 1:2 with steps lw 2 title '" + name_a + "', '' index " + std::to_string(k) +
          " using 1:3 with steps lw 2 title '" + name_b + "'\n";
  }
  gp += "unset multiplot\n";
  const int rc = run_gnuplot("compare-scans", script, gp);
  if (rc == 0) {
    std::filesystem::remove(data);
    std::filesystem::remove(script);
  }
  return rc;
}

int run_compare(const std::vector<std::string>& inputs, const std::map<std::string, std::string>& opt) {
  if (inputs.size() != 2) return usage_error("compare-scans", "expected two sets of scans: REAL SIMULATED");
  Config config;
  if (opt.count("--config")) {
    auto c = load_config(opt.at("--config"));
    if (!c) { std::fprintf(stderr, "segmap compare-scans: %s\n", c.error().c_str()); return 1; }
    config = *c;
  }
  eval::ScanStatisticsParams params;
  params.front_end = config.front_end;
  params.front_end.filter.decimate = opt.count("--decimate") > 0 && config.front_end.filter.decimate;
  params.front_end.description.descriptor = DescriptionParams::Descriptor::kEigen;
  params.front_end.description.turns = 1;
  params.front_end.description.keep_view_points = true;
  params.ground_below_z_m = config.front_end.filter.ground_min_z_m;
  std::vector<eval::ScanStatistics> sets;
  for (const auto& in : inputs) {
    auto s = statistics_of(in, params);
    if (!s) { std::fprintf(stderr, "segmap compare-scans: %s\n", s.error().c_str()); return 1; }
    std::fprintf(stderr, "segmap compare-scans: %s: %zu scans, %zu segments\n", in.c_str(),
                 s->values["scan.points"].size(), s->values["segment.voxels"].size());
    sets.push_back(std::move(*s));
  }
  const auto stats = eval::compare_statistics(sets[0], sets[1]);
  JsonWriter j;
  j.begin_object();
  j.key("a").value(inputs[0]).key("b").value(inputs[1]);
  j.key("decimate").value(params.front_end.filter.decimate);
  double ks_sum = 0;
  j.key("statistics").begin_object();
  for (const auto& c : stats) {
    ks_sum += c.ks;
    j.key(c.name).begin_object();
    j.key("ks").value(c.ks);
    j.key("count_a").value(static_cast<uint64_t>(c.count_a)).key("count_b").value(static_cast<uint64_t>(c.count_b));
    j.key("median_a").value(c.median_a).key("median_b").value(c.median_b);
    if (c.median_a != 0) j.key("median_ratio").value(c.median_b / c.median_a);
    j.key("p10_a").value(c.p10_a).key("p10_b").value(c.p10_b);
    j.key("p90_a").value(c.p90_a).key("p90_b").value(c.p90_b);
    j.end_object();
    std::fprintf(stderr, "segmap compare-scans: %-32s KS %.3f  median %10.4g vs %10.4g\n", c.name.c_str(), c.ks,
                 c.median_a, c.median_b);
  }
  j.end_object();
  j.key("mean_ks").value(stats.empty() ? 0.0 : ks_sum / double(stats.size()));
  j.end_object();
  const std::string report = j.str() + "\n";
  if (!emit_report("compare-scans", opt, report)) return 1;
  if (!opt.count("--plots")) return 0;
  std::filesystem::create_directories(opt.at("--plots"));
  return plot(opt.at("--plots"), std::filesystem::path(inputs[0]).filename().string(),
              std::filesystem::path(inputs[1]).filename().string(), stats);
}

}  // namespace

const Command& compare_command() {
  static const Command cmd{
      "compare-scans",
      "compare-scans REAL SIMULATED [--config F] [--decimate] [--json out.json] [--plots DIR]",
      "How two sets of scans (folders of .bin/.pcd, or KITTI layouts) differ: per point range, elevation and\n"
      "intensity; per scan points, share of a full HDL-64E turn returned, ground share, segments; per segment\n"
      "(each scan segmented alone) voxels, points, aligned extents, grid occupancy, eigen features. Each\n"
      "statistic's Kolmogorov-Smirnov distance (0 alike, 1 apart) and quantiles, and their histograms side by side.",
      {{"--config", true, "TOML configuration: the front end's values (default: built-in)"},
       {"--decimate", false, "keep the configuration's decimation (default: full density)"},
       {"--json", true, "write the report here"},
       {"--plots", true, "draw compare.png into this folder (gnuplot)"}},
      run_compare};
  return cmd;
}

}  // namespace segmap::cli
