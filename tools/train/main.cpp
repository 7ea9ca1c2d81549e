// segmap-train: the trainer behind 'segmap train' (libtorch; optional build).
#include <unistd.h>

#include <charconv>
#include <cmath>
#include <cstdio>

#include "tools/train/options.hpp"
#include "tools/train/trainer.hpp"

namespace {

using namespace segmap;

void print_decoder(const train::DecoderReport& r) {
  std::printf("decoder: validation Lr %.5f before refinement\n", r.start_val_lr);
  for (const auto& e : r.epochs)
    std::printf("decoder epoch %d: %.1f s, rate %.2g, Lr %.5f; validation Lr %.5f\n", e.epoch, e.seconds, e.rate, e.lr,
                e.val_lr);
}

int run(const std::vector<std::string>& args, const std::map<std::string, std::string>& opt) {
  if (args.size() != 1) return cli::usage_error("train", "expected one dataset file");
  if (!opt.count("--out")) return cli::usage_error("train", "needs --out DIR");
  train::TrainParams p;
  // Kinds and ranges were checked by the parser (train_options); IsValid checks the rest.
  p.epochs = cli::value(opt, "--epochs", p.epochs);
  p.descriptor_size = cli::value(opt, "--descriptor", p.descriptor_size);
  p.batch = cli::value(opt, "--batch", p.batch);
  p.threads = cli::value(opt, "--threads", p.threads);
  p.seed = cli::value(opt, "--seed", p.seed);
  p.semantics_epochs = cli::value(opt, "--semantics-epochs", p.semantics_epochs);
  p.learning_rate = cli::value(opt, "--learning-rate", p.learning_rate);
  p.decoder.epochs = cli::value(opt, "--decoder-epochs", p.decoder.epochs);
  if (opt.count("--from")) p.from_model = opt.at("--from");
  p.distill_weight = cli::value(opt, "--distill-weight", p.distill_weight);
  p.distill_turns = cli::value(opt, "--distill-turns", p.distill_turns);
  if (opt.count("--distill-from")) p.distill_from = opt.at("--distill-from");
  if ((opt.count("--distill-turns") || opt.count("--distill-from")) && !opt.count("--distill-weight"))
    return cli::usage_error("train", "--distill-turns and --distill-from need --distill-weight W (W > 0)");
  p.decoder.learning_rate = cli::value(opt, "--decoder-learning-rate", p.decoder.learning_rate);
  p.decoder.gamma = cli::value(opt, "--decoder-gamma", p.decoder.gamma);
  p.autoencoder = opt.count("--autoencoder") > 0;
  p.decoder.augment = opt.count("--decoder-augment") > 0;
  if (opt.count("--semantics-of") && (opt.count("--decoder-of") || opt.count("--from")))
    return cli::usage_error("train", "--semantics-of trains a model file's semantics head alone: not with --decoder-of or --from");
  if (opt.count("--decoder-of") && p.decoder.epochs < 1)
    return cli::usage_error("train", "--decoder-of needs --decoder-epochs N (N >= 1)");
  if (opt.count("--schedule") && !train::parse_schedule(opt.at("--schedule"), &p.schedule))
    return cli::usage_error("train", "--schedule must be constant or cosine, not '" + opt.at("--schedule") + "'");
  if (opt.count("--classes") && !dataset::parse_class_by(opt.at("--classes"), &p.class_by))
    return cli::usage_error("train", "--classes must be object or segment, not '" + opt.at("--classes") + "'");
  std::string why;
  if (!p.IsValid(&why)) return cli::usage_error("train", why);
  auto data = dataset::load_dataset(args[0]);
  if (!data) { std::fprintf(stderr, "segmap train: %s\n", data.error().c_str()); return 1; }
  const bool tty = isatty(STDERR_FILENO);
  auto progress = [tty](const train::Progress& g) {
    if (g.phase == "train") {
      if (!tty && g.step != g.steps) return;
      const int width = 30;
      const int done = static_cast<int>(width * g.step / std::max<size_t>(1, g.steps));
      const long left = std::lround(g.seconds_left / 60);
      std::fprintf(stderr, "\repoch %d/%d [%s%s] %zu/%zu loss %.4f accuracy %.3f, ~%ld:%02ld h left ", g.epoch,
                   g.epochs, std::string(done, '=').c_str(), std::string(width - done, ' ').c_str(), g.step, g.steps,
                   g.loss, g.accuracy, left / 60, left % 60);
      if (g.step == g.steps) std::fprintf(stderr, "\n");
    } else if (g.phase == "decoder") {
      if (!tty && g.step != g.steps) return;
      std::fprintf(stderr, "\rdecoder epoch %d/%d %zu/%zu Lr %.5f ", g.epoch, g.epochs, g.step, g.steps, g.loss);
      if (g.step == g.steps) std::fprintf(stderr, "\n");
    } else if (g.phase == "semantics" && (g.epoch == g.epochs || tty)) {
      std::fprintf(stderr, "\rsemantics head: epoch %d/%d%s", g.epoch, g.epochs, g.epoch == g.epochs ? "\n" : "");
    }
  };
  if (opt.count("--semantics-of")) {
    auto r = train::refine_model_semantics(*data, p, opt.at("--semantics-of"), opt.at("--out"), progress);
    if (!r) { std::fprintf(stderr, "segmap train: %s\n", r.error().c_str()); return 1; }
    std::printf("semantics head: %.3f train / %.3f validation accuracy (%zu / %zu views); validation confusion "
                "(truth other, vehicle, building; called the same):",
                r->train_accuracy, r->validation_accuracy, r->train, r->validation);
    for (const auto& row : r->validation_confusion) std::printf(" [%llu %llu %llu]", static_cast<unsigned long long>(row[0]),
                                                                 static_cast<unsigned long long>(row[1]), static_cast<unsigned long long>(row[2]));
    std::printf("\nwrote %s/model.segmapnn\n", opt.at("--out").c_str());
    return 0;
  }
  if (opt.count("--decoder-of")) {
    auto refined = train::refine_model_decoder(*data, p, opt.at("--decoder-of"), opt.at("--out"), progress);
    if (!refined) { std::fprintf(stderr, "segmap train: %s\n", refined.error().c_str()); return 1; }
    print_decoder(*refined);
    std::printf("wrote %s/model.segmapnn\n", opt.at("--out").c_str());
    return 0;
  }
  auto report = train::train(*data, p, opt.at("--out"), opt.count("--resume") > 0, progress);
  if (!report) { std::fprintf(stderr, "segmap train: %s\n", report.error().c_str()); return 1; }
  for (const auto& e : report->epochs)
    std::printf("epoch %d: %.1f s, loss %.4f (Lc %.4f, Lr %.5f), accuracy %.3f; validation accuracy %.3f, Lr %.5f\n",
                e.epoch, e.seconds, e.loss, e.lc, e.lr, e.accuracy, e.val_accuracy, e.val_lr);
  if (!report->decoder.epochs.empty()) print_decoder(report->decoder);
  std::printf("%d classes, %zu training / %zu validation views on %s; semantics head %.3f train / %.3f validation "
              "(%zu / %zu views)\nwrote %s/model.segmapnn\n",
              report->classes, report->train_observations, report->validation_observations, report->device.c_str(),
              report->semantics_train_accuracy, report->semantics_validation_accuracy, report->semantics_train,
              report->semantics_validation, opt.at("--out").c_str());
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  const cli::Command cmd{"train", train::kTrainSynopsis, train::kTrainSummary, train::train_options(), run};
  auto parsed = cli::parse(cmd, argc - 1, argv + 1);
  if (!parsed) return 2;
  if (parsed->help) return 0;
  return cmd.run(parsed->positional, parsed->options);
}
