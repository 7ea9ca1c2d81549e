#pragma once
// The whole configuration, parsed and validated in one place. Every stage's
// Params struct keeps its documented defaults; a TOML file overrides them.
// Unknown sections or keys, wrong types and out-of-range values are rejected
// with "file:line: section.key: reason".
#include <string>

#include "core/common/result.hpp"
#include "core/odometry/icp_odometry.hpp"
#include "core/pipeline/front_end.hpp"
#include "core/pipeline/localizer.hpp"

namespace segmap {

// Where a robot's poses come from: its recorded odometry (odometry.txt, else
// poses.txt), or ICP scan-to-map registration of its scans (docs/odometry.md).
struct OdometryParams {
  enum class Source { kFile, kIcp };
  Source source = Source::kFile;
  IcpOdometryParams icp;
};

struct Config {
  OdometryParams odometry;
  FrontEndParams front_end;
  LocalizerParams localization;
};

Result<Config> load_config(const std::string& path);
Result<Config> parse_config(const std::string& text, const std::string& name);

}  // namespace segmap
