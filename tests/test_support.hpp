#pragma once
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <string>
#include <vector>

#include "core/local_map/dynamic_voxel_grid.hpp"

namespace segmap::test {

inline std::string shared_path(const std::string& rel) { return std::string(SEGMAP_SHARED_DIR) + "/" + rel; }

// Skips the test, saying why, when the shared data is not beside the project.
#define SEGMAP_REQUIRE_SHARED(rel)                                                                \
  do {                                                                                            \
    if (!std::filesystem::exists(::segmap::test::shared_path(rel)))                               \
      GTEST_SKIP() << "needs " << ::segmap::test::shared_path(rel) << " (../shared is absent)";   \
  } while (0)

// A point set with brute-force radius search: the segmenter's cloud concept
// for arbitrary points (the reference tests use points, not voxels).
struct PointSet {
  std::vector<Eigen::Vector3f> points;
  size_t capacity() const { return points.size(); }
  Eigen::Vector3f centroid(Slot s) const { return points[s]; }
  template <typename F>
  void for_each_neighbor(const Eigen::Vector3f& p, float r, F&& f) const {
    for (Slot s = 0; s < points.size(); ++s)
      if ((points[s] - p).squaredNorm() <= r * r) f(s);
  }
};

// A fresh folder under the system temp dir, removed when the test process
// exits (simulated sequences run to gigabytes; nothing may pile up).
inline std::string temp_dir(const std::string& name) {
  struct Cleaner {
    std::vector<std::filesystem::path> dirs;
    ~Cleaner() {
      std::error_code ec;
      for (const auto& d : dirs) std::filesystem::remove_all(d, ec);
    }
  };
  static Cleaner cleaner;
  auto dir = std::filesystem::temp_directory_path() / ("segmap_test_" + name + "_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  cleaner.dirs.push_back(dir);
  return dir.string();
}

// Per value of n descriptors of D values (row after row): mean and spread
// (population), computed here independently of the code under test.
inline void moments(const std::vector<float>& d, int D, std::vector<double>* mean, std::vector<double>* spread) {
  const size_t n = d.size() / D;
  mean->assign(D, 0.0);
  spread->assign(D, 0.0);
  for (size_t i = 0; i < n; ++i)
    for (int k = 0; k < D; ++k) (*mean)[k] += d[i * D + k] / double(n);
  for (size_t i = 0; i < n; ++i)
    for (int k = 0; k < D; ++k) (*spread)[k] += std::pow(d[i * D + k] - (*mean)[k], 2) / double(n);
  for (auto& v : *spread) v = std::sqrt(v);
}

// Per value: the spread within classes (rows of a class about its mean,
// pooled; class < 0 and classes of one row add nothing), computed here
// independently of the code under test.
inline void within_spread(const std::vector<float>& d, const std::vector<int>& classes, int D,
                          std::vector<double>* spread) {
  const size_t n = d.size() / D;
  spread->assign(D, 0.0);
  double dof = 0;
  for (int c = 0; c <= *std::max_element(classes.begin(), classes.end()); ++c) {
    std::vector<size_t> rows;
    for (size_t i = 0; i < n; ++i)
      if (classes[i] == c) rows.push_back(i);
    if (rows.size() < 2) continue;
    dof += double(rows.size() - 1);
    for (int k = 0; k < D; ++k) {
      double mean = 0;
      for (size_t i : rows) mean += d[i * D + k] / double(rows.size());
      for (size_t i : rows) (*spread)[k] += std::pow(d[i * D + k] - mean, 2);
    }
  }
  for (auto& v : *spread) v = std::sqrt(v / dof);
}

}  // namespace segmap::test
