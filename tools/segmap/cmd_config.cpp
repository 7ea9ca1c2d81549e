// segmap config-reference: the configuration reference (docs/configuration.md)
// from the schema every key is parsed and validated by.
#include <cstdio>

#include "core/config/schema.hpp"
#include "tools/segmap/cli.hpp"

namespace segmap::cli {
namespace {

int run_config_reference(const std::vector<std::string>& inputs, const std::map<std::string, std::string>&) {
  if (!inputs.empty()) return usage_error("config-reference", "takes no arguments");
  std::fputs(config_reference_markdown().c_str(), stdout);
  return 0;
}

}  // namespace

const Command& config_reference_command() {
  static const Command cmd{"config-reference", "config-reference > docs/configuration.md",
                           "Print the configuration reference: every key with its default, range, meaning and whether\n"
                           "a running segmapd applies it on SIGHUP (Markdown, from the schema the parser uses).",
                           {},
                           run_config_reference};
  return cmd;
}

}  // namespace segmap::cli
