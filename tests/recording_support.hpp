#pragma once
// ROS 2 MCAP recordings of simulated robots, written for the tests by the MCAP
// authors' own writer (tests/recordings/write_recording.mjs: npm @mcap/core
// and @foxglove/cdr, installed by scripts/install-deps), so that segmap's
// reader is checked against files it did not write.
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>

#include "test_support.hpp"

namespace segmap::test {

inline std::string recording_writer() { return std::string(SEGMAP_SOURCE_DIR) + "/tests/recordings/write_recording.mjs"; }

// Why recordings cannot be written here ("" when they can).
inline std::string recording_writer_missing() {
  if (std::system("node --version >/dev/null 2>&1") != 0) return "needs node (scripts/install-deps installs it)";
  const std::string modules = std::string(SEGMAP_SOURCE_DIR) + "/tests/recordings/node_modules/@mcap/core";
  if (!std::filesystem::exists(modules))
    return "needs " + modules + " (scripts/install-deps runs npm ci in tests/recordings)";
  if (std::system("lz4 --version >/dev/null 2>&1") != 0) return "needs lz4 (scripts/install-deps installs it)";
  return "";
}

#define SEGMAP_REQUIRE_RECORDING_WRITER()                                        \
  do {                                                                           \
    const std::string why = ::segmap::test::recording_writer_missing();          \
    if (!why.empty()) GTEST_SKIP() << "MCAP recordings: " << why;                \
  } while (0)

// Writes `out` from simulated robot folders: `args` as write_recording.mjs
// takes them ("--compression zstd --robot DIR=/robot0 ..."). "" on success,
// else the writer's output.
inline std::string write_recording(const std::string& out, const std::string& args) {
  const std::string log = out + ".log";
  const std::string cmd = "node " + recording_writer() + " --out " + out + " " + args + " >" + log + " 2>&1";
  const int rc = std::system(cmd.c_str());
  if (rc == 0) return "";
  std::string text = "write_recording.mjs failed (" + cmd + ")";
  if (FILE* f = std::fopen(log.c_str(), "r")) {
    char buf[4096];
    const size_t n = std::fread(buf, 1, sizeof buf, f);
    std::fclose(f);
    text += ": " + std::string(buf, n);
  }
  return text;
}

}  // namespace segmap::test
