// segmap model: write and inspect model files (random weights of the right
// shapes, for tests and benchmarks; optional int8 calibration on scans), and
// standardise the descriptor of a trained one.
#include <charconv>
#include <cstdio>

#include "core/io/scan_source.hpp"
#include "core/pipeline/front_end.hpp"
#include "segmap/kernels/inference.hpp"
#include "tools/dataset/augment.hpp"
#include "tools/dataset/dataset.hpp"
#include "tools/segmap/cli.hpp"

namespace segmap::cli {
namespace {

// The export's last step on a model file of before it (trainer.cpp): the
// descriptor standardised on the same spread of training views, by the spread
// within the dataset's classes (SegMap) or over all views (the autoencoder).
int run_standardize(const std::vector<std::string>& args, const std::map<std::string, std::string>& opt) {
  if (args.size() != 2) return usage_error("model", "standardize takes one model file");
  if (!opt.count("--on") || !opt.count("--out")) return usage_error("model", "standardize needs --on DATASET and --out FILE");
  const size_t max_views = value(opt, "--views", dataset::kStandardizationViews);
  const std::string spread = opt.count("--spread") ? opt.at("--spread") : "within";
  if (spread != "within" && spread != "all") return usage_error("model", "--spread must be within or all, not '" + spread + "'");
  dataset::ClassBy by = dataset::ClassBy::segment;
  if (opt.count("--classes") && !dataset::parse_class_by(opt.at("--classes"), &by))
    return usage_error("model", "--classes must be object or segment, not '" + opt.at("--classes") + "'");
  const auto fail = [](const std::string& why) {
    std::fprintf(stderr, "segmap model: %s\n", why.c_str());
    return 1;
  };
  kernels::Model m;
  std::string error;
  if (!kernels::load_model(args[1], &m, &error)) return fail(error);
  auto data = dataset::load_dataset(opt.at("--on"));
  if (!data) return fail(data.error());
  const std::vector<size_t> views = dataset::spread_views(*data, max_views);
  const std::vector<int> classes =
      spread == "within" ? dataset::classes_of(dataset::assign_classes(*data, 2, by), views) : std::vector<int>{};
  if (!kernels::standardize_descriptor(&m, dataset::spread_grids(*data, views), classes, &error))
    return fail(opt.at("--on") + ": " + error);
  if (!kernels::save_model(m, opt.at("--out"), &error)) return fail(error);
  const std::string how = spread == "within" ? std::string("within ") + dataset::class_by_name(by) + " classes" : "over all views";
  std::printf("wrote %s (descriptor standardised on %zu views of %s, spread %s)\n", opt.at("--out").c_str(),
              views.size(), opt.at("--on").c_str(), how.c_str());
  return 0;
}

int run_model(const std::vector<std::string>& args, const std::map<std::string, std::string>& opt) {
  if (args.empty()) return usage_error("model", "expected 'random', 'info' or 'standardize'");
  const std::string verb = args[0];
  if (verb == "standardize") return run_standardize(args, opt);
  if (verb == "info") {
    if (args.size() != 2) return usage_error("model", "info takes one model file");
    kernels::Model m;
    std::string error;
    uint32_t crc = 0;
    if (!kernels::load_model(args[1], &m, &error, &crc)) { std::fprintf(stderr, "segmap model: %s\n", error.c_str()); return 1; }
    size_t params = 0;
    for (const auto* l : {&m.dense1, &m.dense2, &m.sem1, &m.sem2, &m.dec_dense}) params += l->w.size() + l->b.size();
    for (const auto* l : {&m.conv1, &m.conv2, &m.conv3, &m.deconv1, &m.deconv2, &m.deconv3}) params += l->w.size() + l->b.size();
    std::printf("%s: descriptor %d, %zu fp32 parameters, int8 encoder layers: %s, standardised descriptor: %s, crc 0x%08x\n",
                args[1].c_str(), m.descriptor_size, params, m.has_int8 ? "yes" : "no",
                m.descriptor_mean.empty() ? "no" : "yes", crc);
    return 0;
  }
  if (verb != "random") return usage_error("model", "unknown verb '" + verb + "' (random, info, standardize)");
  if (args.size() != 1) return usage_error("model", "random takes no positional argument");
  if (!opt.count("--out")) return usage_error("model", "random needs --out FILE");
  const uint64_t seed = value<uint64_t>(opt, "--seed", 1);
  const int size = value(opt, "--descriptor", 64);
  kernels::Model m = kernels::random_model(seed, size);
  if (opt.count("--calibrate")) {
    // Calibration grids: the front end's network inputs on the given scans.
    auto src = io::open_scan_source({opt.at("--calibrate")});
    if (!src) { std::fprintf(stderr, "segmap model: %s\n", src.error().c_str()); return 2; }
    FrontEnd fe(FrontEndParams{});
    std::vector<kernels::SegmentGrid> grids;
    for (size_t i = 0; i < src->files.size() && grids.size() < 200; ++i) {
      auto scan = io::load_scan(src->files[i]);
      if (!scan) { std::fprintf(stderr, "segmap model: %s\n", scan.error().c_str()); return 1; }
      StampedPose pose;
      if (!src->poses.empty()) pose.pose = src->poses[i];
      for (const auto& d : fe.process(*scan, pose).described) grids.push_back(d.grid);
    }
    if (grids.empty()) { std::fprintf(stderr, "segmap model: no segments in %s to calibrate on\n", opt.at("--calibrate").c_str()); return 1; }
    kernels::quantize_model(&m, grids);
    std::printf("calibrated int8 layers on %zu segment views\n", grids.size());
  }
  std::string error;
  if (!kernels::save_model(m, opt.at("--out"), &error)) { std::fprintf(stderr, "segmap model: %s\n", error.c_str()); return 1; }
  std::printf("wrote %s (random weights, seed %llu, descriptor %d%s)\n", opt.at("--out").c_str(),
              static_cast<unsigned long long>(seed), size, m.has_int8 ? ", int8 layers" : "");
  return 0;
}

}  // namespace

const Command& model_command() {
  static const Command cmd{
      "model",
      "model random --out FILE [--seed S] [--descriptor N] [--calibrate SCANS] | model info FILE |\n"
      "      model standardize FILE --on DATASET [--spread within|all] [--classes segment|object] [--views N] --out FILE",
      "Write a model file with random (Xavier) weights of the network's shapes, optionally with int8 layers\n"
      "calibrated on the segments of a scan folder; describe a model file; or standardise a model's descriptor\n"
      "(each value's mean and spread over N views of a training dataset, the spread within its classes or over\n"
      "all views, as 'segmap train' exports SegMap or the autoencoder).",
      {{"--out", true, "model file to write"},
       {"--on", true, "standardize: the training dataset ('segmap dataset build')"},
       {"--views", true, "standardize: views spread over it (default 4096)", Kind::kInteger, 2},
       {"--spread", true, "standardize: within (the classes' views about their mean; default) or all (every view)"},
       {"--classes", true, "standardize: the classes of --spread within, segment (default, as scripts/train-model) or object"},
       {"--seed", true, "weight seed (default 1)", Kind::kInteger, 0},
       {"--descriptor", true, "descriptor size (default 64)", Kind::kInteger, 1, 4096},
       {"--calibrate", true, "scan folder (KITTI layout or .pcd/.ply/.bin) whose segments calibrate int8 layers"}},
      run_model};
  return cmd;
}

}  // namespace segmap::cli
