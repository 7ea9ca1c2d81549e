#pragma once
// The whole configuration, parsed and validated in one place. Every stage's
// Params struct keeps its documented defaults; a TOML file overrides them.
// Unknown sections or keys, wrong types and out-of-range values are rejected
// with "file:line: section.key: reason".
#include <string>

#include "core/common/result.hpp"
#include "core/pipeline/front_end.hpp"
#include "core/pipeline/localizer.hpp"

namespace segmap {

struct Config {
  FrontEndParams front_end;
  LocalizerParams localization;
};

Result<Config> load_config(const std::string& path);
Result<Config> parse_config(const std::string& text, const std::string& name);

}  // namespace segmap
