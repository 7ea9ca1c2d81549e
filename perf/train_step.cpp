// One training step of the SegMap network in libtorch (what `segmap train`
// does per batch: encode, decode, classify, L = Lc + 200 Lr, backward, Adam),
// as the trainer computes it (tools/train/net.cpp: the decoder with
// convolutions and GEMMs, pooling before the rectifier) and as the network is
// written with libtorch's own layers (ConvTranspose3d; the trainer's code
// before it had its own), on the same weights, run in turns in one process:
// seconds per step (median, min, max) and the ratio.
//   perf_train_step [--steps N] [--threads T] [--batch B] [--classes C] [--json out.json]
#include <malloc.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <string>
#include <vector>

#include "core/common/command_line.hpp"
#include "core/common/files.hpp"
#include "core/common/json.hpp"
#include "segmap/kernels/cpu_features.hpp"
#include "tools/train/net.hpp"

using namespace segmap;
using segmap::train::SegMapNet;

namespace {

// The network as written with libtorch's modules.
torch::Tensor encode_as_written(SegMapNet& net, const torch::Tensor& grids, const torch::Tensor& scales) {
  namespace F = torch::nn::functional;
  auto x = F::max_pool3d(torch::relu(net->conv1(grids)), F::MaxPool3dFuncOptions(2));
  x = F::max_pool3d(torch::relu(net->conv2(x)), F::MaxPool3dFuncOptions(2));
  x = torch::relu(net->conv3(x));
  x = torch::cat({x.permute({0, 2, 3, 4, 1}).reshape({x.size(0), 16384}), scales}, 1);
  x = net->dropout_dense1(net->bn_dense1(torch::relu(net->dense1(x))));
  return torch::relu(net->descriptor(x));
}

torch::Tensor decode_as_written(SegMapNet& net, const torch::Tensor& d) {
  using torch::indexing::Slice;
  const int64_t n = d.size(0);
  auto x = torch::relu(net->dec_dense(d)).view({n, 8, 8, 4, 32}).permute({0, 4, 1, 2, 3});
  x = torch::relu(net->deconv1(x)).index({Slice(), Slice(), Slice(0, 16), Slice(0, 16), Slice(0, 8)});
  x = torch::relu(net->deconv2(x)).index({Slice(), Slice(), Slice(0, 32), Slice(0, 32), Slice(0, 16)});
  return net->deconv3(x).reshape({n, 32 * 32 * 16});
}

// Seconds per step, sorted once all are in: median, min (front), max (back).
struct Times {
  std::vector<double> s;
  double median() const { return s[s.size() / 2]; }
};

}  // namespace

int main(int argc, char** argv) {
  int steps = 7, threads = 2, batch = 64, classes = 876;  // the shipped model's classes
  std::string json_out;
  CLI::App app("One training step of the trainer (libtorch), timed.", "perf_train_step");
  app.add_option("--steps", steps, "steps timed (default 7)")->check(segmap::command_line::value_check(segmap::command_line::Kind::kInteger, 1));
  app.add_option("--threads", threads, "libtorch threads (default 2)")->check(segmap::command_line::value_check(segmap::command_line::Kind::kInteger, 1));
  app.add_option("--batch", batch, "views per batch (default 64)")->check(segmap::command_line::value_check(segmap::command_line::Kind::kInteger, 1));
  app.add_option("--classes", classes, "segment classes of the classifier head (default 876, the shipped model's)")
      ->check(segmap::command_line::value_check(segmap::command_line::Kind::kInteger, 1));
  app.add_option("--json", json_out, "write the results here");
  if (auto exit_code = segmap::command_line::parse(app, argc, argv, "perf_train_step")) return *exit_code;
  // As the trainer does (tools/train/trainer.cpp): no heap given back.
  mallopt(M_MMAP_MAX, 0);
  mallopt(M_TRIM_THRESHOLD, -1);
  torch::set_num_threads(threads);
  torch::manual_seed(1);
  SegMapNet net(64, classes);
  net->train();
  torch::optim::Adam opt(net->parameters(), torch::optim::AdamOptions(1e-3));
  // Occupancy like a segment's: a few per cent of the grid.
  const auto grids = (torch::rand({batch, 1, 32, 32, 16}) < 0.03).to(torch::kFloat);
  const auto scales = torch::rand({batch, 3});
  const auto labels = torch::randint(classes, {batch}, torch::kLong);
  auto step = [&](bool ours) {
    const auto t0 = std::chrono::steady_clock::now();
    opt.zero_grad();
    const auto desc = ours ? net->encode(grids, scales) : encode_as_written(net, grids, scales);
    const auto logits = ours ? net->decode_logits(desc) : decode_as_written(net, desc);
    const auto lr = train::weighted_bce(logits, grids.reshape({batch, -1}), 0.9);
    const auto loss = 200.0 * lr + torch::nn::functional::cross_entropy(net->classify(desc), labels);
    loss.backward();
    opt.step();
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  };
  step(true), step(false);  // first touches of every buffer: not timed
  Times ours, reference;
  for (int i = 0; i < steps; ++i) ours.s.push_back(step(true)), reference.s.push_back(step(false));
  for (Times* t : {&ours, &reference}) std::sort(t->s.begin(), t->s.end());
  const std::string cpu = kernels::detect_cpu_features().brand;
  const double m_ours = ours.median(), m_ref = reference.median();
  std::printf("perf_train_step on %s, %d threads, batch %d, %d classes, %d steps each, in turns:\n", cpu.c_str(),
              threads, batch, classes, steps);
  std::printf("  the trainer's network     %.3f s/step (min %.3f, max %.3f)\n", m_ours, ours.s.front(), ours.s.back());
  std::printf("  as written with libtorch  %.3f s/step (min %.3f, max %.3f)\n", m_ref, reference.s.front(),
              reference.s.back());
  std::printf("  ratio %.2fx\n", m_ref / m_ours);
  if (!json_out.empty()) {
    JsonWriter j;
    j.begin_object().key("cpu").value(cpu).key("threads").value(static_cast<uint64_t>(threads));
    j.key("batch").value(static_cast<uint64_t>(batch)).key("classes").value(static_cast<uint64_t>(classes));
    j.key("steps").value(static_cast<uint64_t>(steps));
    j.key("trainer_s_per_step").value(m_ours).key("as_written_s_per_step").value(m_ref);
    j.key("ratio").value(m_ref / m_ours).end_object();
    if (auto s = write_file_atomically(json_out, j.str() + "\n", false); !s) {
      std::fprintf(stderr, "perf_train_step: %s\n", s.error().c_str());
      return 1;
    }
  }
  return 0;
}
