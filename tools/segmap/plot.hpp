#pragma once
// Writes a gnuplot script and runs it (PNG plots of replay, eval, reconstruct).
#include <cstdio>
#include <cstdlib>
#include <string>

#include "core/common/files.hpp"

namespace segmap::cli {

// 0 on success; otherwise says on stderr what went wrong and returns 1.
inline int run_gnuplot(const std::string& command, const std::string& script_path, const std::string& script) {
  if (auto s = write_file_atomically(script_path, script, false); !s) {
    std::fprintf(stderr, "segmap %s: %s\n", command.c_str(), s.error().c_str());
    return 1;
  }
  if (std::system("command -v gnuplot >/dev/null 2>&1") != 0) {
    std::fprintf(stderr, "segmap %s: plots need gnuplot (scripts/install-deps installs gnuplot-nox); the data and %s are written\n",
                 command.c_str(), script_path.c_str());
    return 1;
  }
  const std::string cmd = "gnuplot '" + script_path + "'";
  if (std::system(cmd.c_str()) != 0) {
    std::fprintf(stderr, "segmap %s: gnuplot failed on %s\n", command.c_str(), script_path.c_str());
    return 1;
  }
  return 0;
}

}  // namespace segmap::cli
