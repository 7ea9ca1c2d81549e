// segmap dataset: training and evaluation sets of segment observation
// sequences with ground-truth objects (from simulated or SemanticKITTI-
// labelled folders), or imported from segmappy databases.
#include <cstdio>
#include <map>

#include "core/config/config.hpp"
#include "tools/dataset/dataset.hpp"
#include "tools/segmap/cli.hpp"

namespace segmap::cli {
namespace {

void print_info(const std::string& name, const dataset::Dataset& d) {
  const auto seqs = dataset::sequence_ranges(d);
  const auto classes = dataset::assign_classes(d);
  size_t points = 0, labelled = 0;
  size_t semantic[4] = {0, 0, 0, 0};  // other, vehicle, building, unknown
  for (const auto& o : d.observations) {
    points += o.points.size();
    labelled += o.object != 0;
    ++semantic[o.semantic == dataset::kUnknownSemantic ? 3 : o.semantic];
  }
  std::printf("%s: %zu runs, %zu sequences, %zu observations (%zu with an object; other %zu, vehicle %zu, building %zu, "
              "unlabelled %zu), %d classes of 2+ views, %zu correspondences between passes (%zu pairs of one object), "
              "%.1f points per view\n",
              name.c_str(), d.sources.size(), seqs.size(), d.observations.size(), labelled, semantic[0], semantic[1],
              semantic[2], semantic[3], classes.count, dataset::correspondences(d).size(),
              dataset::correspondences(d, dataset::same_object_correspondence()).size(),
              d.observations.empty() ? 0.0 : double(points) / double(d.observations.size()));
}

int run_dataset(const std::vector<std::string>& args, const std::map<std::string, std::string>& opt) {
  if (args.empty()) return usage_error("dataset", "expected 'build', 'import' or 'info'");
  const std::string verb = args[0];
  const std::vector<std::string> inputs(args.begin() + 1, args.end());
  if (verb == "info") {
    if (inputs.size() != 1) return usage_error("dataset", "info takes one dataset file");
    auto d = dataset::load_dataset(inputs[0]);
    if (!d) { std::fprintf(stderr, "segmap dataset: %s\n", d.error().c_str()); return 1; }
    print_info(inputs[0], *d);
    return 0;
  }
  if (verb != "build" && verb != "import") return usage_error("dataset", "unknown verb '" + verb + "' (build, import, info)");
  if (inputs.empty()) return usage_error("dataset", verb + " needs at least one folder");
  if (!opt.count("--out")) return usage_error("dataset", verb + " needs --out FILE");
  dataset::Dataset d;
  if (verb == "import") {
    for (const auto& folder : inputs) {
      auto part = dataset::import_segmappy(folder);
      if (!part) { std::fprintf(stderr, "segmap dataset: %s\n", part.error().c_str()); return 1; }
      // Folders are separate recordings: keep their objects apart.
      uint32_t offset = 0;
      for (const auto& o : d.observations) offset = std::max(offset, o.object);
      for (auto& o : part->observations) o.object += o.object != 0 ? offset : 0;
      dataset::append(&d, std::move(*part));
    }
  } else {
    dataset::BuildParams params;
    if (opt.count("--config")) {
      auto c = load_config(opt.at("--config"));
      if (!c) { std::fprintf(stderr, "segmap dataset: %s\n", c.error().c_str()); return 2; }
      params.front_end = c->front_end;
      params.front_end.description.keep_view_points = true;
    }
    const auto progress = [&](size_t r, size_t i, size_t n) {
      if (i % 50 == 0 || i == n) std::fprintf(stderr, "\r%s: scan %zu/%zu%s", inputs[r].c_str(), i, n, i == n ? "\n" : "");
    };
    Status s;
    if (opt.count("--unlabelled")) {
      dataset::UnlabelledParams unlabelled;
      unlabelled.build = params;
      dataset::UnlabelledReport report;
      s = dataset::build_unlabelled(inputs, recording_topics(opt), unlabelled, &d, &report, progress);
      if (s)
        std::printf("%zu scans: %zu sequences; joined: %zu by the front end's merges, %zu by overlap (%zu across passes); "
                    "%zu classes, %zu of them seen on several passes\n",
                    report.scans, report.sequences, report.merges, report.overlaps, report.across_passes, report.classes,
                    report.classes_across_passes);
    } else {
      s = dataset::build_from_folders(inputs, params, &d, progress);
    }
    if (!s) { std::fprintf(stderr, "segmap dataset: %s\n", s.error().c_str()); return 1; }
  }
  if (Status s = dataset::save_dataset(d, opt.at("--out")); !s) {
    std::fprintf(stderr, "segmap dataset: %s\n", s.error().c_str());
    return 1;
  }
  print_info(opt.at("--out"), d);
  return 0;
}

}  // namespace

const Command& dataset_command() {
  static const Command cmd{
      "dataset",
      "dataset build ROBOT... --out FILE [--config F] [--unlabelled] | dataset import SEGMAPPY_DIR... --out FILE |\n"
      "dataset info FILE",
      "Build a training/evaluation set of segment observation sequences from labelled KITTI-layout folders\n"
      "(segmap sim output: front end on the ground-truth poses, each view given the object most of its voxels\n"
      "belong to) or, with --unlabelled, from a robot's own folders or ROS 2 recordings with poses and no labels\n"
      "(classes from the front end's merges and from overlap between passes under the poses: docs/training.md);\n"
      "import segmappy databases (segments/labels/matches/merge_events_database.csv), or describe one.",
      with_recording_topics({{"--out", true, "dataset file to write"},
       {"--config", true, "TOML configuration of the front end (default: built-in values)"},
       {"--unlabelled", false, "no labels: classes from merges and overlap under the poses (folders or FILE.mcap[#/NS])"}}),
      run_dataset};
  return cmd;
}

}  // namespace segmap::cli
