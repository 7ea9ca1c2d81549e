// segmap eval-real: the descriptor on real scans. Semantics against
// SemanticKITTI labels and KITTI object boxes, retrieval between the two
// passes of a real revisit among every other real segment, and ranks of
// segments tracked across unlabelled scans; the eigen features beside it.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <sstream>

#include "core/common/files.hpp"
#include "core/common/json.hpp"
#include "core/config/config.hpp"
#include "core/description/turns.hpp"
#include "core/io/kitti.hpp"
#include "tools/eval/eval.hpp"
#include "tools/eval/real.hpp"
#include "tools/segmap/cli.hpp"
#include "tools/segmap/plot.hpp"

namespace segmap::cli {
namespace {

bool parse_turns(const std::string& text, std::vector<int>* out) {
  std::stringstream in(text);
  std::string item;
  while (std::getline(in, item, ',')) {
    int t = 0;
    auto [p, ec] = std::from_chars(item.data(), item.data() + item.size(), t);
    if (ec != std::errc() || p != item.data() + item.size() || t < 1 || t > kMaxTurns) return false;
    out->push_back(t);
  }
  return !out->empty();
}

void write_semantics(JsonWriter& j, const eval::SemanticsReport& s) {
  j.begin_object();
  j.key("segments_scored").value(static_cast<uint64_t>(s.scored()));
  j.key("accuracy").value(s.accuracy());
  j.key("vehicle_recall").value(s.recall(dataset::kVehicle));
  j.key("building_recall").value(s.recall(dataset::kBuilding));
  j.key("other_recall").value(s.recall(dataset::kOtherClass));
  j.key("building_called_vehicle").value(s.called_vehicle(dataset::kBuilding));
  j.key("other_called_vehicle").value(s.called_vehicle(dataset::kOtherClass));
  j.key("confusion").begin_array();  // rows: truth other, vehicle, building; columns: predicted
  for (const auto& row : s.confusion) j.array(row.begin(), row.end());
  j.end_array();
  j.key("by_class").begin_object();
  for (const auto& [c, counts] : s.by_class) {
    j.key(eval::kitti_class_name(c)).begin_object();
    j.key("segments").value(static_cast<uint64_t>(counts[0] + counts[1] + counts[2]));
    j.key("called_other").value(static_cast<uint64_t>(counts[0]));
    j.key("called_vehicle").value(static_cast<uint64_t>(counts[1]));
    j.key("called_building").value(static_cast<uint64_t>(counts[2]));
    j.end_object();
  }
  j.end_object();
  j.key("unlabelled_segments").value(static_cast<uint64_t>(s.unknown));
  j.key("unlabelled_called_vehicle").value(static_cast<uint64_t>(s.unknown_predicted[dataset::kVehicle]));
  j.end_object();
}

void write_retrieval(JsonWriter& j, const eval::RevisitRetrieval& r) {
  j.begin_object();
  j.key("queries").value(static_cast<uint64_t>(r.queries));
  j.key("database").value(static_cast<uint64_t>(r.database));
  j.key("positives").value(static_cast<uint64_t>(r.positives));
  j.key("negatives").value(static_cast<uint64_t>(r.negatives));
  j.key("auc").value(r.auc);
  j.key("top1").value(r.top1).key("top5").value(r.top5);
  j.key("median_rank").value(r.median_rank);
  j.key("max_rank").value(static_cast<uint64_t>(r.max_rank));
  j.key("mean_reciprocal_rank").value(r.mean_reciprocal_rank);
  j.key("ranks").array(r.ranks.begin(), r.ranks.end());
  j.end_object();
}

void write_tracks(JsonWriter& j, const eval::TrackRanks& t) {
  j.begin_object();
  j.key("tracks").value(static_cast<uint64_t>(t.tracks)).key("views").value(static_cast<uint64_t>(t.views));
  j.key("median_rank").value(t.median_rank).key("top1").value(t.top1).key("top5").value(t.top5);
  j.key("mean_reciprocal_rank").value(t.mean_reciprocal_rank);
  j.end_object();
}

// One PNG per revisit: the ROC of every descriptor. The data files are removed once drawn.
int plot_revisit(const std::string& dir, const std::string& name,
                 const std::vector<std::pair<std::string, eval::RevisitRetrieval>>& rows) {
  std::string plot = "set terminal png size 900,800 noenhanced\nset output '" + dir + "/" + name +
                     "_roc.png'\nset xlabel 'false positive rate'\nset ylabel 'true positive rate'\n"
                     "set logscale x\nset xrange [1e-3:1]\nset yrange [0:1]\nset key bottom right\n"
                     "set title '" + name + ": real revisit retrieval (L2 distance threshold)'\nplot ";
  std::vector<std::string> files;
  for (size_t k = 0; k < rows.size(); ++k) {
    const auto& r = rows[k].second;
    std::string dat;
    for (size_t i = 0; i < r.fpr.size(); ++i)
      dat += std::to_string(std::max(r.fpr[i], 1e-4)) + " " + std::to_string(r.tpr[i]) + "\n";
    files.push_back(dir + "/" + name + "_roc_" + rows[k].first + ".dat");
    if (auto s = write_file_atomically(files.back(), dat, false); !s) {
      std::fprintf(stderr, "segmap eval-real: %s\n", s.error().c_str());
      return 1;
    }
    char title[160];
    std::snprintf(title, sizeof title, "%s (AUC %.3f, top-1 %.0f %%)", rows[k].first.c_str(), r.auc, 100 * r.top1);
    plot += std::string(k ? ", " : "") + "'" + files.back() + "' using 1:2 with lines lw 2 title '" + title + "'";
  }
  files.push_back(dir + "/" + name + "_roc.gp");
  const int rc = run_gnuplot("eval-real", files.back(), plot + "\n");
  if (rc == 0)
    for (const auto& f : files) std::filesystem::remove(f);
  return rc;
}

int run_eval_real(const std::vector<std::string>& inputs, const std::map<std::string, std::string>& opt) {
  if (inputs.empty()) return usage_error("eval-real", "expected folders of real scans");
  if (!opt.count("--model")) return usage_error("eval-real", "needs --model M");
  eval::RealEvalOptions options;
  options.turns.clear();
  if (!parse_turns(opt.count("--turns") ? opt.at("--turns") : "1,8", &options.turns))
    return usage_error("eval-real", "--turns expects a comma-separated list of integers in [1, " +
                                        std::to_string(kMaxTurns) + "]");
  options.decimate = opt.count("--decimate") > 0;
  Config config;
  if (opt.count("--config")) {
    auto c = load_config(opt.at("--config"));
    if (!c) { std::fprintf(stderr, "segmap eval-real: %s\n", c.error().c_str()); return 1; }
    config = *c;
  }
  kernels::Model model;
  std::string why;
  if (!kernels::load_model(opt.at("--model"), &model, &why)) { std::fprintf(stderr, "segmap eval-real: %s\n", why.c_str()); return 1; }
  const kernels::Network net(std::move(model));
  auto evaluated = eval::evaluate_real(inputs, config, net, options,
                                       [](const std::string& m) { std::fprintf(stderr, "segmap eval-real: %s\n", m.c_str()); });
  if (!evaluated) { std::fprintf(stderr, "segmap eval-real: %s\n", evaluated.error().c_str()); return 1; }
  const eval::RealEvaluation& ev = *evaluated;
  const eval::RealSegments& segs = ev.segments;

  JsonWriter j;
  j.begin_object();
  j.key("model").value(opt.at("--model"));
  j.key("config").value(opt.count("--config") ? opt.at("--config") : "built-in defaults");
  j.key("decimate").value(ev.decimate);
  j.key("semantics_precision").value(ev.semantics_precision == kernels::Precision::kInt8 ? "int8" : "fp32");
  j.key("segments").value(static_cast<uint64_t>(segs.data.observations.size()));
  j.key("sets").begin_array();
  std::vector<std::pair<std::string, std::vector<std::pair<std::string, eval::RevisitRetrieval>>>> plots;
  for (const auto& r : ev.sets) {
    j.begin_object();
    j.key("dir").value(r.dir);
    j.key("kind").value(eval::real_kind_name(r.kind));
    if (r.kind == eval::RealKind::kUnlabelled) {
      j.key("tracking").value("front end on ICP odometry poses: one track per persistent segment id");
      j.key("tracked_" + ev.descriptors.front().name);
      write_tracks(j, r.tracked_segmap);
      j.key("tracked_eigen");
      write_tracks(j, r.tracked_eigen);
      j.end_object();
      continue;
    }
    j.key("scan_groups").value(static_cast<uint64_t>(r.runs.size()));
    j.key("semantics");
    write_semantics(j, r.semantics);
    if (r.kind == eval::RealKind::kRevisit) {
      const eval::RevisitTruth& truth = r.truth;
      j.key("later_segments").value(static_cast<uint64_t>(truth.later.size()));
      j.key("queries").begin_array();  // the later pass's segments with a counterpart, in the ranks' order
      for (size_t q = 0; q < truth.later.size(); ++q) {
        if (truth.positives[q].empty()) continue;
        const size_t i = truth.later[q];
        j.begin_object();
        j.key("class").value(eval::kitti_class_name(segs.kitti_class[i]));
        j.key("instance").value(static_cast<int64_t>(io::instance_id(segs.label[i])));
        j.key("points").value(static_cast<uint64_t>(segs.data.observations[i].points.size()));
        j.key("positives").value(static_cast<uint64_t>(truth.positives[q].size()));
        j.end_object();
      }
      j.end_array();
      j.key("retrieval").begin_object();
      std::vector<std::pair<std::string, eval::RevisitRetrieval>> rows;
      for (size_t d = 0; d < ev.descriptors.size(); ++d) {
        const auto& x = r.retrieval[d];
        std::fprintf(stderr, "segmap eval-real: %s %s: top-1 %.2f top-5 %.2f median rank %.0f max %zu, AUC %.4f (%zu queries, %zu in the database)\n",
                     r.dir.c_str(), ev.descriptors[d].name.c_str(), x.top1, x.top5, x.median_rank, x.max_rank, x.auc,
                     x.queries, x.database);
        j.key(ev.descriptors[d].name);
        write_retrieval(j, x);
        rows.push_back({ev.descriptors[d].name, x});
      }
      j.end_object();
      plots.push_back({std::filesystem::path(r.dir).filename().string(), std::move(rows)});
    }
    j.end_object();
  }
  j.end_array();
  j.key("semantics_semantickitti");
  write_semantics(j, ev.semantickitti);
  j.key("semantics_kitti_object_boxes");
  write_semantics(j, ev.boxes);
  std::fprintf(stderr, "segmap eval-real: SemanticKITTI semantics: vehicles %.2f recall, buildings %.2f recall; called vehicle: %.2f of buildings, %.2f of others (%zu segments)\n",
               ev.semantickitti.recall(dataset::kVehicle), ev.semantickitti.recall(dataset::kBuilding),
               ev.semantickitti.called_vehicle(dataset::kBuilding), ev.semantickitti.called_vehicle(dataset::kOtherClass),
               ev.semantickitti.scored());
  std::fprintf(stderr, "segmap eval-real: KITTI object boxes: vehicles %.2f recall, others called vehicle %.2f (%zu segments)\n",
               ev.boxes.recall(dataset::kVehicle), ev.boxes.called_vehicle(dataset::kOtherClass), ev.boxes.scored());
  j.key("localization_turns").value(static_cast<int64_t>(config.front_end.description.turns));
  j.key("localizations").begin_array();
  for (const auto& l : ev.localizations) {
    j.begin_object();
    j.key("source").value(l.source).key("target").value(l.target);
    j.key("pairs").value(static_cast<uint64_t>(l.pairs));
    j.key("same_set").value(l.same_set);
    if (l.truth_known)
      j.key("true").value(l.is_true).key("translation_error_m").value(l.translation_error_m)
          .key("rotation_error_deg").value(l.rotation_error_deg);
    j.end_object();
    std::fprintf(stderr, "segmap eval-real: %s localized on %s, %zu pairs", l.source.c_str(), l.target.c_str(), l.pairs);
    if (l.truth_known) std::fprintf(stderr, ": %.3f m, %.3f deg from the truth", l.translation_error_m, l.rotation_error_deg);
    std::fprintf(stderr, "\n");
  }
  j.end_array();
  j.end_object();
  const std::string report = j.str() + "\n";
  if (!emit_report("eval-real", opt, report)) return 1;
  if (!opt.count("--plots")) return 0;
  const std::string dir = opt.at("--plots");
  std::filesystem::create_directories(dir);
  for (const auto& [name, rows] : plots)
    if (int rc = plot_revisit(dir, name, rows); rc != 0) return rc;
  return 0;
}

}  // namespace

const Command& eval_real_command() {
  static const Command cmd{
      "eval-real",
      "eval-real --model M SET... [--config F] [--turns 1,8] [--decimate] [--json out.json] [--plots DIR]",
      "The descriptor on real scans. Each SET is a folder, told by its layout: a/ and b/ (a revisit: two\n"
      "labelled KITTI-layout passes whose poses.txt share a frame), label_2/ (KITTI object boxes), velodyne/\n"
      "or .bin with .label beside them (SemanticKITTI labels; a folder with poses.txt is accumulated on them,\n"
      "else each scan is segmented alone), or unlabelled .pcd/.ply/.bin scans (segments tracked on ICP odometry).\n"
      "Reports semantics (confusion, per class), revisit retrieval among every other set's segments (AUC,\n"
      "ranks) per turns and precision with the eigen features beside it, and tracked-segment ranks.",
      {{"--model", true, "SegMap model file"},
       {"--config", true, "TOML configuration: the front end's values and description.int8 for semantics (default: built-in)"},
       {"--turns", true, "descriptor turns to evaluate, comma-separated (default 1,8)"},
       {"--decimate", false, "keep the configuration's decimation (default: full density, as single scans need)"},
       {"--json", true, "write the report here"},
       {"--plots", true, "draw each revisit's ROC into this folder (gnuplot)"}},
      run_eval_real};
  return cmd;
}

}  // namespace segmap::cli
