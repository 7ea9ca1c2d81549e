// segmap train: runs segmap-train (the optional libtorch build) from the
// folder this executable lives in, so that segmap itself never loads libtorch.
#include <unistd.h>

#include <cstdio>
#include <filesystem>

#include "tools/segmap/cli.hpp"
#include "tools/train/options.hpp"

namespace segmap::cli {
namespace {

int run_train(const std::vector<std::string>& args, const std::map<std::string, std::string>& opt) {
  // Misuse is misuse with or without the trainer (the trainer checks the rest).
  if (args.size() != 1) return usage_error("train", "expected one dataset file");
  if (!opt.count("--out")) return usage_error("train", "needs --out DIR");
  std::error_code ec;
  const auto self = std::filesystem::read_symlink("/proc/self/exe", ec);
  const std::string trainer = (ec ? std::filesystem::path(".") : self.parent_path()) / "segmap-train";
  if (access(trainer.c_str(), X_OK) != 0) {
    std::fprintf(stderr,
                 "segmap train: %s not found: this build has no trainer (libtorch was not found at configure time);\n"
                 "  install it with 'scripts/install-deps --train', then rebuild with 'scripts/build'\n",
                 trainer.c_str());
    return 1;
  }
  std::vector<std::string> argv_s{trainer};
  argv_s.insert(argv_s.end(), args.begin(), args.end());
  for (const auto& [k, v] : opt) {
    argv_s.push_back(k);
    for (const auto& o : train::train_options())
      if (o.name == k && o.takes_value) argv_s.push_back(v);
  }
  std::vector<char*> argv;
  for (auto& s : argv_s) argv.push_back(s.data());
  argv.push_back(nullptr);
  execv(trainer.c_str(), argv.data());
  std::perror(("segmap train: " + trainer).c_str());
  return 1;
}

}  // namespace

const Command& train_command() {
  static const Command cmd{"train", train::kTrainSynopsis, train::kTrainSummary, train::train_options(), run_train};
  return cmd;
}

}  // namespace segmap::cli
