// segmap: the command-line tool. One subcommand per job; each has --help.
#include <cstdio>
#include <cstring>
#include <string>

#include "tools/segmap/cli.hpp"

namespace segmap::cli {
const Command& segment_command();
const Command& sim_command();
const Command& model_command();
const Command& replay_command();
const Command& dataset_command();
const Command& train_command();
const Command& eval_command();
const Command& eval_real_command();
const Command& compare_command();
const Command& config_reference_command();
const Command& reconstruct_command();
const Command& send_command();
const Command& batches_command();
}

int main(int argc, char** argv) {
  using namespace segmap::cli;
  const Command* commands[] = {&segment_command(), &sim_command(), &model_command(), &replay_command(),
                              &dataset_command(), &train_command(), &eval_command(), &eval_real_command(), &compare_command(),
                              &config_reference_command(),
                              &reconstruct_command(), &send_command(), &batches_command()};
  auto overview = [&](FILE* out) {
    std::fprintf(out, "usage: segmap <command> [options]\n\ncommands:\n");
    for (const Command* c : commands) std::fprintf(out, "  %-17s %s\n", c->name.c_str(), c->summary.c_str());
    std::fprintf(out, "\n'segmap <command> --help' describes one command.\n");
  };
  if (argc < 2) {
    std::fprintf(stderr, "segmap: no command given (see 'segmap --help')\n");
    return 2;
  }
  const std::string name = argv[1];
  if (name == "--help" || name == "-h" || name == "help") {
    overview(stdout);
    return 0;
  }
  for (const Command* c : commands) {
    if (c->name != name) continue;
    auto parsed = parse(*c, argc - 2, argv + 2);
    if (!parsed) return 2;
    if (parsed->help) return 0;
    return c->run(parsed->positional, parsed->options);
  }
  std::fprintf(stderr, "segmap: unknown command '%s' (see 'segmap --help')\n", name.c_str());
  return 2;
}
