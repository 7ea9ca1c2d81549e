// Descriptor inference speed, one thread, per segment: the dense reference,
// the portable path and the AVX2 path, encoder (batch 1 and 32) and decoder;
// the encoder also with the shipped trained model.
// Inputs: segment grids made from the real scans by the front end when
// ../shared is there, else synthetic surface grids of the same occupancy.
// Counters: dense MACs per segment, the equivalent GMAC/s, and that rate as a
// fraction of this core's measured 256-bit FMA peak.
//   perf_kernels --benchmark_out=out.json --benchmark_out_format=json
#include <benchmark/benchmark.h>

#include <filesystem>
#include <memory>
#include <random>

#include "core/io/pcd.hpp"
#include "core/pipeline/front_end.hpp"
#include "segmap/kernels/inference.hpp"

double measure_fma256_gmacs();

using namespace segmap;
using namespace segmap::kernels;

namespace {

std::vector<SegmentGrid> load_grids() {
  std::vector<SegmentGrid> grids;
  const std::string dir = std::string(SEGMAP_SHARED_DIR) + "/data/mulls_demo_16scans/demo_data/pcd";
  if (std::filesystem::exists(dir)) {
    FrontEnd fe(FrontEndParams{});
    for (int i = 0; i < 16 && grids.size() < 64; ++i) {
      char name[32];
      std::snprintf(name, sizeof name, "/%06d.pcd", i);
      auto scan = io::read_pcd(dir + name);
      if (!scan) break;
      for (const auto& d : fe.process(*scan, StampedPose{0.1 * i, Eigen::Isometry3d::Identity()}).described)
        grids.push_back(d.grid);
    }
  }
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(0, 1);
  while (grids.size() < 64) {  // synthetic: a tilted surface, ~3 % occupied
    SegmentGrid g;
    const double a = u(rng), b = u(rng);
    for (int x = 0; x < kGridX; ++x)
      for (int y = 0; y < kGridY; ++y) {
        const int z = static_cast<int>(8 + a * (x - 16) * 0.3 + b * (y - 16) * 0.2);
        if (z >= 0 && z < kGridZ && u(rng) < 0.5) g.occupancy[grid_index(x, y, z)] = 1;
      }
    g.scale = {4, 3, 2};
    grids.push_back(g);
  }
  return grids;
}

Model quantized_random_model(const std::vector<SegmentGrid>& grids) {
  Model m = random_model(1);
  quantize_model(&m, std::vector<SegmentGrid>(grids.begin(), grids.begin() + 16));
  return m;
}

// The shipped model (trained weights: other sparsity than random ones).
Model shipped_model() {
  Model m;
  std::string why;
  if (!load_model(std::string(SEGMAP_SOURCE_DIR) + "/models/segmap64.segmapnn", &m, &why)) return Model{};
  return m;
}

struct Fixture {
  std::vector<SegmentGrid> grids = load_grids();
  Network net{quantized_random_model(grids)};
  Model trained = shipped_model();
  std::unique_ptr<Network> shipped = trained.has_int8 ? std::make_unique<Network>(trained) : nullptr;
  double peak = measure_fma256_gmacs();
  double occupancy = [this] {
    double s = 0;
    for (const auto& g : grids) s += g.occupied;
    return s / grids.size() / kGridVoxels;
  }();
};
Fixture& fixture() {
  static Fixture f;
  return f;
}

void counters(benchmark::State& state, double macs_per_segment, int segments) {
  auto& f = fixture();
  state.counters["dense_MACs_per_segment"] = macs_per_segment;
  state.counters["segments"] = benchmark::Counter(segments * static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
  const double gmacs = macs_per_segment * segments * static_cast<double>(state.iterations());
  state.counters["GMACs_equivalent"] = benchmark::Counter(gmacs / 1e9, benchmark::Counter::kIsRate);
  state.counters["peak_fma256_GMACs"] = f.peak;
  state.counters["grid_occupancy"] = f.occupancy;
}

void BM_EncoderReference(benchmark::State& state) {
  auto& f = fixture();
  float out[64];
  size_t i = 0;
  for (auto _ : state) {
    reference_describe(f.net.model(), f.grids[i++ % f.grids.size()], out);
    benchmark::DoNotOptimize(out);
  }
  counters(state, kEncoderMacs, 1);
}

// Encoder throughput of one network: args isa, batch, precision.
void run_encoder(benchmark::State& state, const Network& net, const std::string& label) {
  auto& f = fixture();
  const Isa isa = static_cast<Isa>(state.range(0));
  const int batch = static_cast<int>(state.range(1));
  const Precision precision = static_cast<Precision>(state.range(2));
  if (!isa_supported(isa, detect_cpu_features())) { state.SkipWithError("CPU lacks this ISA"); return; }
  Workspace ws(net, batch);
  std::vector<float> out(static_cast<size_t>(batch) * 64);
  size_t first = 0;
  for (auto _ : state) {
    const size_t at = first % (f.grids.size() - batch + 1);
    net.describe(isa, precision, f.grids.data() + at, batch, out.data(), &ws);
    benchmark::DoNotOptimize(out.data());
    first += batch;
  }
  counters(state, kEncoderMacs, batch);
  state.SetLabel(label + isa_name(isa) + (precision == Precision::kInt8 ? " int8" : " fp32"));
}

void BM_Encoder(benchmark::State& state) { run_encoder(state, fixture().net, ""); }

void BM_EncoderShipped(benchmark::State& state) {
  if (!fixture().shipped) { state.SkipWithError("models/segmap64.segmapnn did not load"); return; }
  run_encoder(state, *fixture().shipped, "shipped model ");
}

void BM_Decoder(benchmark::State& state) {
  auto& f = fixture();
  const Isa isa = static_cast<Isa>(state.range(0));
  if (!isa_supported(isa, detect_cpu_features())) { state.SkipWithError("CPU lacks this ISA"); return; }
  Workspace ws(f.net, 1);
  std::vector<float> desc(64), out(kGridVoxels);
  f.net.describe(isa, Precision::kFp32, f.grids.data(), 1, desc.data(), &ws);
  for (auto _ : state) {
    f.net.decode(isa, desc.data(), 1, out.data(), &ws);
    benchmark::DoNotOptimize(out.data());
  }
  counters(state, kDecoderMacs, 1);
  state.SetLabel(isa_name(isa));
}

}  // namespace

BENCHMARK(BM_EncoderReference)->Unit(benchmark::kMillisecond)->MinTime(0.5);
BENCHMARK(BM_Encoder)
    ->ArgsProduct({{static_cast<int>(Isa::kScalar), static_cast<int>(Isa::kAvx2), static_cast<int>(Isa::kAvx2Vnni),
                    static_cast<int>(Isa::kAvx512)},
                   {1, 32},
                   {static_cast<int>(Precision::kFp32), static_cast<int>(Precision::kInt8)}})
    ->ArgNames({"isa", "batch", "int8"})
    ->Unit(benchmark::kMillisecond)
    ->MinTime(0.5);
BENCHMARK(BM_EncoderShipped)
    ->ArgsProduct({{static_cast<int>(Isa::kAvx2), static_cast<int>(Isa::kAvx512)},
                   {1, 32},
                   {static_cast<int>(Precision::kFp32), static_cast<int>(Precision::kInt8)}})
    ->ArgNames({"isa", "batch", "int8"})
    ->Unit(benchmark::kMillisecond)
    ->MinTime(0.5);
BENCHMARK(BM_Decoder)->Arg(static_cast<int>(Isa::kScalar))->Arg(static_cast<int>(Isa::kAvx2))
    ->Arg(static_cast<int>(Isa::kAvx512))->ArgName("isa")
    ->Unit(benchmark::kMillisecond)->MinTime(0.5);

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  const auto cpu = detect_cpu_features();
  benchmark::AddCustomContext("cpu_brand", cpu.brand);
  benchmark::AddCustomContext("grids", std::to_string(fixture().grids.size()));
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
