// FLANN index types against FLANN's linear search, k = 40, one thread, for map
// sizes 1k-100k and the two descriptor sizes (7 eigen features, 64 CNN).
// The policy in core/matching/target_map.cpp is chosen from these numbers.
//   perf_knn [--json out.json]
#include <flann/flann.hpp>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <random>
#include <string>

#include "core/common/command_line.hpp"
#include "core/common/files.hpp"
#include "core/common/json.hpp"
#include "segmap/kernels/cpu_features.hpp"

int main(int argc, char** argv) {
  std::string json_out;
  CLI::App app("kNN in descriptor space (k = 40) over maps of growing size.", "perf_knn");
  app.add_option("--json", json_out, "write the results here");
  if (auto exit_code = segmap::command_line::parse(app, argc, argv, "perf_knn")) return *exit_code;
  segmap::JsonWriter j;
  j.begin_object().key("cpu").value(segmap::kernels::detect_cpu_features().brand).key("k").value(40).key("results").begin_array();
  std::mt19937 rng(1);
  std::uniform_real_distribution<float> u(0, 1);
  for (int dim : {7, 64})
    for (int n : {1000, 10000, 100000}) {
      std::vector<float> data(static_cast<size_t>(n) * dim), queries(200 * static_cast<size_t>(dim));
      for (auto& v : data) v = u(rng);
      for (auto& v : queries) v = u(rng);
      flann::Matrix<float> m(data.data(), n, dim);
      struct Kind { const char* name; flann::IndexParams params; int checks; };
      const Kind kinds[] = {{"linear", flann::LinearIndexParams(), flann::FLANN_CHECKS_UNLIMITED},
                            {"kdtree_single_exact", flann::KDTreeSingleIndexParams(10), flann::FLANN_CHECKS_UNLIMITED},
                            {"kdtree4_approx_checks128", flann::KDTreeIndexParams(4), 128}};
      for (const auto& kind : kinds) {
        flann::Index<flann::L2<float>> index(m, kind.params);
        const auto t0 = std::chrono::steady_clock::now();
        index.buildIndex();
        const double build_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
        std::vector<int> idx(40);
        std::vector<float> dist(40);
        flann::Matrix<int> mi(idx.data(), 1, 40);
        flann::Matrix<float> md(dist.data(), 1, 40);
        flann::SearchParams sp(kind.checks);
        std::vector<double> ms;
        for (int q = 0; q < 200; ++q) {
          flann::Matrix<float> mq(queries.data() + static_cast<size_t>(q) * dim, 1, dim);
          const auto t1 = std::chrono::steady_clock::now();
          index.knnSearch(mq, mi, md, 40, sp);
          ms.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t1).count());
        }
        std::sort(ms.begin(), ms.end());
        std::printf("dim %2d n %6d %-26s build %8.2f ms  query median %.4f ms\n", dim, n, kind.name, build_ms, ms[100]);
        j.begin_object().key("dim").value(dim).key("n").value(n).key("index").value(kind.name).key("build_ms").value(build_ms)
            .key("query_median_ms").value(ms[100]).end_object();
      }
    }
  j.end_array().end_object();
  if (!json_out.empty()) segmap::write_file_atomically(json_out, j.str() + "\n");
  return 0;
}
