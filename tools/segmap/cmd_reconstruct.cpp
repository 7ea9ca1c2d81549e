// segmap reconstruct: a saved map decoded back into points (PLY), coloured by
// semantic class, and a bird's-eye PNG.
#include <cstdio>
#include <filesystem>

#include "core/config/config.hpp"
#include "core/pipeline/reconstruction.hpp"
#include "tools/segmap/cli.hpp"
#include "tools/segmap/plot.hpp"

namespace segmap::cli {
namespace {

int run_reconstruct(const std::vector<std::string>& args, const std::map<std::string, std::string>& opt) {
  if (args.size() != 1) return usage_error("reconstruct", "expected one map file");
  if (!opt.count("--ply") && !opt.count("--png")) return usage_error("reconstruct", "needs --ply FILE and/or --png FILE");
  Config config;
  if (opt.count("--config")) {
    auto c = load_config(opt.at("--config"));
    if (!c) { std::fprintf(stderr, "segmap reconstruct: %s\n", c.error().c_str()); return 2; }
    config = *c;
  }
  // Without --threshold the config's, so that a service's map decodes here as its SIGUSR1 export does.
  const float threshold = value(opt, "--threshold", static_cast<float>(config.daemon.export_threshold));
  if (!(threshold > 0.f)) return usage_error("reconstruct", "--threshold expects a probability in (0, 1], not 0");
  std::string model_path = opt.count("--model") ? opt.at("--model") : config.front_end.description.model;
  if (model_path.empty()) return usage_error("reconstruct", "needs --model M (or a config whose description.model is set)");
  kernels::Model model;
  std::string why;
  uint32_t model_crc = 0;
  if (!kernels::load_model(model_path, &model, &why, &model_crc)) { std::fprintf(stderr, "segmap reconstruct: %s\n", why.c_str()); return 1; }
  const kernels::Network net(std::move(model));
  Localizer localizer(config.localization);  // takes the map's descriptor identity
  if (Status s = localizer.load(args[0]); !s) { std::fprintf(stderr, "segmap reconstruct: %s\n", s.error().c_str()); return 1; }
  // Only the model that described a map decodes it (the turn count does not
  // matter: the decoder reads each view's descriptor as aligned).
  const DescriptorIdentity& made_by = localizer.descriptor();
  if (made_by.known() && (made_by.method != "cnn" || made_by.model_crc != model_crc)) {
    std::fprintf(stderr, "segmap reconstruct: %s: its descriptors were made by %s, not by %s\n", args[0].c_str(),
                 made_by.describe().c_str(), model_path.c_str());
    return 1;
  }
  ReconstructionStats stats;
  auto cloud = reconstruct_map(localizer, net, threshold, &stats);
  if (!cloud) { std::fprintf(stderr, "segmap reconstruct: %s: %s\n", args[0].c_str(), cloud.error().c_str()); return 1; }
  std::printf("%zu segments decoded into %zu points at decoder probability >= %.2f (%zu without an alignment skipped)\n",
              stats.segments, stats.points, threshold, stats.skipped);
  if (opt.count("--ply")) {
    if (Status s = io::write_ply(opt.at("--ply"), *cloud); !s) { std::fprintf(stderr, "segmap reconstruct: %s\n", s.error().c_str()); return 1; }
    std::printf("wrote %s\n", opt.at("--ply").c_str());
  }
  if (opt.count("--png")) {
    const std::string png = opt.at("--png");
    const std::string dat = png + ".dat";
    std::string text;
    const size_t step = std::max<size_t>(1, cloud->positions.size() / 400000);
    for (size_t i = 0; i < cloud->positions.size(); i += step) {
      const auto& p = cloud->positions[i];
      const auto& c = cloud->colours[i];
      char line[96];
      std::snprintf(line, sizeof line, "%.2f %.2f %d\n", p.x(), p.y(), (c[0] << 16) | (c[1] << 8) | c[2]);
      text += line;
    }
    if (auto s = write_file_atomically(dat, text, false); !s) { std::fprintf(stderr, "segmap reconstruct: %s\n", s.error().c_str()); return 1; }
    std::string script = "set terminal png size 1400,1200\nset output '" + png +
                         "'\nset size ratio -1\nset title 'segmap map reconstruction from above (red vehicle, "
                         "blue building, green other)'\nunset key\n";
    if (text.empty())  // gnuplot refuses an empty file: say so on the picture
      script += "set xrange [-1:1]\nset yrange [-1:1]\nset label 'no voxel reached the threshold' at 0,0 center\nplot 1/0\n";
    else
      script += "plot '" + dat + "' using 1:2:3 with dots lc rgb variable\n";
    if (int rc = run_gnuplot("reconstruct", png + ".gp", script); rc != 0) return rc;
    // The plot's data (megabytes) and script served gnuplot only.
    std::filesystem::remove(dat);
    std::filesystem::remove(png + ".gp");
    std::printf("wrote %s\n", png.c_str());
  }
  return 0;
}

}  // namespace

const Command& reconstruct_command() {
  static const Command cmd{
      "reconstruct",
      "reconstruct MAP_FILE --model M [--ply out.ply] [--png view.png] [--threshold P] [--config F]",
      "Decode every segment of a saved map (descriptor -> decoder -> voxels with probability >= P -> back\n"
      "through the segment's alignment into the world frame) into a PLY coloured by semantic class (labels =\n"
      "segment ids), and draw it from above.",
      {{"--model", true, "model file whose descriptor built the map (default: the config's description.model)"},
       {"--ply", true, "write the points here"},
       {"--png", true, "draw the bird's-eye view here (gnuplot)"},
       {"--threshold", true, "decoder probability threshold P (default: the config's daemon.export_threshold, 0.75)",
        Kind::kNumber, 0, 1},
       {"--config", true, "TOML configuration (the map's back-end parameters)"}},
      run_reconstruct};
  return cmd;
}

}  // namespace segmap::cli
