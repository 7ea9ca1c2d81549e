// segmap model: write and inspect model files (random weights of the right
// shapes until the trainer ships one; optional int8 calibration on scans).
#include <charconv>
#include <cstdio>

#include "core/io/scan_source.hpp"
#include "core/pipeline/front_end.hpp"
#include "segmap/kernels/inference.hpp"
#include "tools/segmap/cli.hpp"

namespace segmap::cli {
namespace {

int run_model(const std::vector<std::string>& args, const std::map<std::string, std::string>& opt) {
  if (args.empty()) return usage_error("model", "expected 'random' or 'info'");
  const std::string verb = args[0];
  if (verb == "info") {
    if (args.size() != 2) return usage_error("model", "info takes one model file");
    kernels::Model m;
    std::string error;
    if (!kernels::load_model(args[1], &m, &error)) { std::fprintf(stderr, "segmap model: %s\n", error.c_str()); return 1; }
    size_t params = 0;
    for (const auto* l : {&m.dense1, &m.dense2, &m.sem1, &m.sem2, &m.dec_dense}) params += l->w.size() + l->b.size();
    for (const auto* l : {&m.conv1, &m.conv2, &m.conv3, &m.deconv1, &m.deconv2, &m.deconv3}) params += l->w.size() + l->b.size();
    std::printf("%s: descriptor %d, %zu fp32 parameters, int8 encoder layers: %s\n", args[1].c_str(), m.descriptor_size,
                params, m.has_int8 ? "yes" : "no");
    return 0;
  }
  if (verb != "random") return usage_error("model", "unknown verb '" + verb + "' (random, info)");
  if (args.size() != 1) return usage_error("model", "random takes no positional argument");
  if (!opt.count("--out")) return usage_error("model", "random needs --out FILE");
  uint64_t seed = 1;
  int size = 64;
  auto num = [&](const char* key, auto* v) {
    if (!opt.count(key)) return true;
    const std::string& s = opt.at(key);
    auto [p, ec] = std::from_chars(s.data(), s.data() + s.size(), *v);
    return ec == std::errc() && p == s.data() + s.size();
  };
  if (!num("--seed", &seed)) return usage_error("model", "--seed expects an integer");
  if (!num("--descriptor", &size) || size < 1 || size > 4096) return usage_error("model", "--descriptor expects 1..4096");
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
      "model random --out FILE [--seed S] [--descriptor N] [--calibrate SCANS] | model info FILE",
      "Write a model file with random (Xavier) weights of the network's shapes, optionally with int8 layers\n"
      "calibrated on the segments of a scan folder; or describe a model file.",
      {{"--out", true, "model file to write"},
       {"--seed", true, "weight seed (default 1)"},
       {"--descriptor", true, "descriptor size (default 64)"},
       {"--calibrate", true, "scan folder (KITTI layout or .pcd/.bin) whose segments calibrate int8 layers"}},
      run_model};
  return cmd;
}

}  // namespace segmap::cli
