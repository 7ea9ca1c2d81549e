#include "tools/train/trainer.hpp"

#include <malloc.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <numbers>
#include <numeric>
#include <random>

#include "core/common/files.hpp"
#include "core/common/json.hpp"
#include "core/description/preprocess.hpp"
#include "core/description/turns.hpp"
#include "segmap/kernels/inference.hpp"
#include "tools/train/export.hpp"
#include "tools/train/net.hpp"

namespace segmap::train {
namespace {

using dataset::Classes;
using dataset::Dataset;

struct Batch {
  torch::Tensor grids, scales, labels;
};

// Network inputs of observations idx[begin, end): augmented when rng is given.
Batch make_batch(const Dataset& d, const std::vector<size_t>& idx, size_t begin, size_t end, const std::vector<int>& labels,
                 const dataset::AugmentParams& augment, std::mt19937_64* rng, torch::Device device) {
  const int64_t n = static_cast<int64_t>(end - begin);
  Batch b;
  b.grids = torch::zeros({n, 1, kernels::kGridX, kernels::kGridY, kernels::kGridZ});
  b.scales = torch::zeros({n, 3});
  b.labels = torch::zeros({n}, torch::kInt64);
  float* g = b.grids.data_ptr<float>();
  float* s = b.scales.data_ptr<float>();
  int64_t* l = b.labels.data_ptr<int64_t>();
  kernels::SegmentGrid grid;
  std::vector<Eigen::Vector3f> scratch;
  for (int64_t k = 0; k < n; ++k) {
    const size_t i = idx[begin + k];
    dataset::make_grid(d.observations[i].points, augment, rng, &scratch, &grid);
    for (int v = 0; v < kernels::kGridVoxels; ++v) g[k * kernels::kGridVoxels + v] = grid.occupancy[v];
    for (int a = 0; a < 3; ++a) s[k * 3 + a] = grid.scale[a];
    l[k] = labels.empty() ? 0 : labels[i];
  }
  if (device != torch::kCPU) {
    b.grids = b.grids.to(device);
    b.scales = b.scales.to(device);
    b.labels = b.labels.to(device);
  }
  return b;
}

// The classes and the training/validation split a run draws from its
// dataset: one function, so that a refinement of a model file draws the
// split its training drew.
struct RunSplit {
  Classes classes;
  dataset::Split split;
};
RunSplit draw_split(const Dataset& data, const TrainParams& p) {
  RunSplit r{dataset::assign_classes(data, p.min_class_size, p.class_by), {}};
  r.split = dataset::split_by_sequence(data, r.classes, p.validation_fraction, p.seed);
  return r;
}

// Distillation (TrainParams::distill_weight): every observation's target, the
// teacher's standardised descriptor of its plain view as the mean over turns
// (what the product computes with description.turns), made once by the
// kernels; and the teacher's standardisation, which the student's raw
// descriptor goes through before it is compared.
struct Distillation {
  torch::Tensor targets;       // observations x D
  torch::Tensor mean, scale;   // D: standardised = (raw - mean) / scale
  bool on() const { return targets.defined(); }
  // Mean over the batch and the values of (standardised(raw) - target)^2.
  torch::Tensor loss(const torch::Tensor& raw, const std::vector<size_t>& idx, size_t b0, size_t b1) const {
    std::vector<int64_t> rows(idx.begin() + static_cast<std::ptrdiff_t>(b0), idx.begin() + static_cast<std::ptrdiff_t>(b1));
    const auto target = targets.index_select(0, torch::tensor(rows, torch::kInt64).to(targets.device()));
    return ((raw - mean) / scale - target).pow(2).mean();
  }
};

Result<Distillation> distillation(const Dataset& d, const TrainParams& p, torch::Device device) {
  const std::string& path = p.distill_from.empty() ? p.from_model : p.distill_from;
  if (path.empty()) return Error{"train: distillation needs a teacher (--distill-from, or --from)"};
  kernels::Model teacher;
  std::string why;
  if (!kernels::load_model(path, &teacher, &why)) return Error{"train: " + why};
  if (teacher.descriptor_size != p.descriptor_size)
    return Error{"train: " + path + ": a descriptor of " + std::to_string(teacher.descriptor_size) + " values, this run's " +
                 std::to_string(p.descriptor_size)};
  if (teacher.descriptor_mean.empty()) return Error{"train: " + path + ": not standardised (segmap model standardize)"};
  kernels::Isa isa;
  if (!kernels::select_isa(&isa, &why)) return Error{"train: " + why};
  Distillation out;
  const int64_t n = static_cast<int64_t>(d.observations.size()), D = p.descriptor_size;
  out.mean = torch::from_blob(teacher.descriptor_mean.data(), {D}, torch::kFloat32).clone().to(device);
  out.scale = torch::from_blob(teacher.descriptor_scale.data(), {D}, torch::kFloat32).clone().to(device);
  const kernels::Network net(std::move(teacher));
  constexpr int kBatch = 64;
  kernels::Workspace ws(net, kBatch);
  torch::Tensor targets = torch::empty({n, D}, torch::kFloat32);
  std::vector<kernels::SegmentGrid> grids, turned;
  for (int64_t b0 = 0; b0 < n; b0 += kBatch) {
    const int64_t b1 = std::min(n, b0 + kBatch);
    grids.assign(static_cast<size_t>(b1 - b0), {});
    turned.clear();
    for (int64_t i = b0; i < b1; ++i) {
      const auto& points = d.observations[static_cast<size_t>(i)].points;
      preprocess_segment(points, &grids[static_cast<size_t>(i - b0)]);
      append_turned_grids(points, p.distill_turns, &turned);
    }
    describe_turn_mean(net, isa, kernels::Precision::kFp32, grids.data(), turned.data(), static_cast<int>(b1 - b0),
                       p.distill_turns, targets.data_ptr<float>() + b0 * D, &ws);
  }
  out.targets = targets.to(device);
  return out;
}

// The decoder refinement runs on the run's threads and seed.
DecoderParams decoder_params(const TrainParams& p) {
  DecoderParams d = p.decoder;
  d.threads = p.threads;
  d.seed = p.seed;
  return d;
}

std::function<void(const DecoderProgress&)> decoder_progress(const std::function<void(const Progress&)>& progress) {
  if (!progress) return {};
  return [progress](const DecoderProgress& g) {
    progress({.phase = "decoder", .epoch = g.epoch, .epochs = g.epochs, .step = g.step, .steps = g.steps, .loss = g.lr});
  };
}

void decoder_json(const DecoderReport& r, const DecoderParams& p, JsonWriter* j) {
  j->begin_object();
  j->key("learning_rate").value(p.learning_rate).key("schedule").value("cosine");
  j->key("final_rate_fraction").value(p.final_rate_fraction).key("gamma").value(p.gamma).key("augment").value(p.augment);
  j->key("start_val_lr").value(r.start_val_lr);
  j->key("epochs").begin_array();
  for (const auto& e : r.epochs) {
    j->begin_object();
    j->key("epoch").value(e.epoch).key("seconds").value(e.seconds).key("rate").value(e.rate);
    j->key("lr").value(e.lr).key("val_lr").value(e.val_lr);
    j->end_object();
  }
  j->end_array();
  j->end_object();
}

// SegMap's descriptor is standardised by its spread within the training
// classes (a diagonal metric learned from the same labels as Lc); the
// autoencoder, which never learns from the classes, by its spread over all views.
bool standardized_within_classes(const TrainParams& p) { return !p.autoencoder; }

std::string log_json(const TrainReport& r, const TrainParams& p) {
  JsonWriter j;
  j.begin_object();
  j.key("device").value(r.device);
  j.key("descriptor_size").value(p.descriptor_size);
  j.key("autoencoder").value(p.autoencoder);
  if (!p.from_model.empty()) j.key("from_model").value(p.from_model);
  j.key("classes").value(r.classes);
  // The autoencoder too: its views and their split come from the classes.
  j.key("classes_by").value(dataset::class_by_name(p.class_by));
  j.key("train_observations").value(static_cast<uint64_t>(r.train_observations));
  j.key("validation_observations").value(static_cast<uint64_t>(r.validation_observations));
  j.key("batch").value(p.batch);
  j.key("threads").value(p.threads);
  j.key("learning_rate").value(p.learning_rate);
  j.key("schedule").value(schedule_name(p.schedule));
  if (p.schedule != TrainParams::Schedule::constant) j.key("final_rate_fraction").value(p.final_rate_fraction);
  j.key("descriptor_spread").value(standardized_within_classes(p) ? "within classes" : "all views");
  if (p.distill_weight > 0) {
    j.key("distill").begin_object();
    j.key("weight").value(p.distill_weight).key("turns").value(p.distill_turns);
    j.key("from").value(p.distill_from.empty() ? p.from_model : p.distill_from);
    j.end_object();
  }
  j.key("epochs").begin_array();
  for (const auto& e : r.epochs) {
    j.begin_object();
    j.key("epoch").value(e.epoch).key("seconds").value(e.seconds).key("loss").value(e.loss);
    j.key("rate").value(learning_rate_at(p, e.epoch - 1, 0, 1));  // at the epoch's start
    j.key("lc").value(e.lc).key("lr").value(e.lr).key("accuracy").value(e.accuracy);
    j.key("val_lc").value(e.val_lc).key("val_lr").value(e.val_lr).key("val_accuracy").value(e.val_accuracy);
    if (p.distill_weight > 0) j.key("ld").value(e.ld).key("val_ld").value(e.val_ld);
    j.end_object();
  }
  j.end_array();
  j.key("semantics").begin_object();
  j.key("train_accuracy").value(r.semantics_train_accuracy);
  j.key("validation_accuracy").value(r.semantics_validation_accuracy);
  j.key("train").value(static_cast<uint64_t>(r.semantics_train));
  j.key("validation").value(static_cast<uint64_t>(r.semantics_validation));
  j.end_object();
  if (!r.decoder.epochs.empty()) {
    j.key("decoder");
    decoder_json(r.decoder, p.decoder, &j);
  }
  j.end_object();
  return j.str() + "\n";
}

// The checkpoint: network, optimiser, and what must match on --resume.
void save_checkpoint(const std::string& path, SegMapNet& net, torch::optim::Adam& opt, const TrainReport& r,
                     const TrainParams& p) {
  torch::serialize::OutputArchive ar, net_ar, opt_ar;
  net->save(net_ar);
  opt.save(opt_ar);
  ar.write("net", net_ar);
  ar.write("optimizer", opt_ar);
  ar.write("epoch", torch::tensor(static_cast<int64_t>(r.epochs.size())));
  ar.write("shape", torch::tensor({static_cast<int64_t>(p.descriptor_size), static_cast<int64_t>(r.classes),
                                   static_cast<int64_t>(p.autoencoder), static_cast<int64_t>(r.train_observations)}));
  std::vector<double> logs;
  for (const auto& e : r.epochs)
    logs.insert(logs.end(), {double(e.epoch), e.seconds, e.loss, e.lc, e.lr, e.accuracy, e.val_lc, e.val_lr, e.val_accuracy});
  ar.write("log", torch::tensor(logs, torch::kFloat64));
  ar.write("learning_rate", torch::tensor(p.learning_rate, torch::kFloat64));
  ar.write("schedule", torch::tensor({static_cast<double>(p.schedule), static_cast<double>(p.epochs), p.final_rate_fraction},
                                     torch::kFloat64));
  ar.write("class_by", torch::tensor(static_cast<int64_t>(p.class_by)));
  std::vector<double> distill = {p.distill_weight, double(p.distill_turns)};
  for (const auto& e : r.epochs) distill.insert(distill.end(), {e.ld, e.val_ld});
  ar.write("distill", torch::tensor(distill, torch::kFloat64));
  const std::string tmp = path + ".tmp";
  ar.save_to(tmp);
  std::filesystem::rename(tmp, path);
}

Status load_checkpoint(const std::string& path, SegMapNet& net, torch::optim::Adam& opt, TrainReport* r,
                       const TrainParams& p) {
  try {
    torch::serialize::InputArchive ar, net_ar, opt_ar;
    ar.load_from(path);
    torch::Tensor shape, log, epoch;
    ar.read("shape", shape);
    ar.read("log", log);
    ar.read("epoch", epoch);
    // Before the shape: other classes are another class count too. Checkpoints
    // older than the option trained on object classes.
    torch::Tensor class_by;
    const auto saved_by = ar.try_read("class_by", class_by) ? static_cast<dataset::ClassBy>(class_by.item<int64_t>())
                                                            : dataset::ClassBy::object;
    if (saved_by != p.class_by)
      return Error{path + ": checkpoint trained on classes by " + dataset::class_by_name(saved_by) +
                   "; this run asks for classes by " + dataset::class_by_name(p.class_by)};
    const auto s = shape.accessor<int64_t, 1>();
    if (s[0] != p.descriptor_size || s[1] != r->classes || s[2] != int64_t(p.autoencoder) ||
        s[3] != int64_t(r->train_observations))
      return Error{path + ": checkpoint of another run (descriptor " + std::to_string(s[0]) + ", " + std::to_string(s[1]) +
                   " classes, " + std::to_string(s[3]) + " training observations; this run: " +
                   std::to_string(p.descriptor_size) + ", " + std::to_string(r->classes) + ", " +
                   std::to_string(r->train_observations) + ")"};
    // libtorch's optimiser state does not bring its learning rate back; a run
    // that asks for another one would silently change the rate half-way.
    // Checkpoints older than the option were all trained at the reference's.
    torch::Tensor rate;
    const double saved_rate = ar.try_read("learning_rate", rate) ? rate.item<double>() : 1e-4;
    if (std::abs(saved_rate - p.learning_rate) > 1e-9 * p.learning_rate)
      return Error{path + ": checkpoint trained at learning rate " + std::to_string(saved_rate) + "; this run asks for " +
                   std::to_string(p.learning_rate)};
    // A cosine is drawn over the whole run: another length or floor would
    // jump the rate at the resumed epoch. Older checkpoints kept the rate.
    torch::Tensor schedule;
    const bool has_schedule = ar.try_read("schedule", schedule);
    const auto saved = has_schedule ? static_cast<TrainParams::Schedule>(static_cast<int>(schedule[0].item<double>()))
                                    : TrainParams::Schedule::constant;
    if (saved != p.schedule)
      return Error{path + ": checkpoint trained with the " + schedule_name(saved) + " rate schedule; this run asks for " +
                   schedule_name(p.schedule)};
    if (saved != TrainParams::Schedule::constant &&
        (schedule[1].item<double>() != p.epochs || schedule[2].item<double>() != p.final_rate_fraction))
      return Error{path + ": checkpoint's " + schedule_name(saved) + " rate schedule spans " +
                   std::to_string(static_cast<int>(schedule[1].item<double>())) + " epochs down to " +
                   std::to_string(schedule[2].item<double>()) + " of the rate; this run asks for " +
                   std::to_string(p.epochs) + " epochs down to " + std::to_string(p.final_rate_fraction)};
    ar.read("net", net_ar);
    ar.read("optimizer", opt_ar);
    net->load(net_ar);
    opt.load(opt_ar);
    const auto l = log.accessor<double, 1>();
    for (int64_t i = 0; i + 9 <= l.size(0); i += 9)
      r->epochs.push_back({int(l[i]), l[i + 1], l[i + 2], l[i + 3], l[i + 4], l[i + 5], l[i + 6], l[i + 7], l[i + 8]});
    if (static_cast<int64_t>(r->epochs.size()) != epoch.item<int64_t>()) return Error{path + ": epoch log damaged"};
    // Another distillation is another loss. Older checkpoints had none.
    torch::Tensor distill;
    if (ar.try_read("distill", distill)) {
      const auto t = distill.accessor<double, 1>();
      if (t[0] != p.distill_weight || (p.distill_weight > 0 && t[1] != p.distill_turns))
        return Error{path + ": checkpoint trained with distillation weight " + std::to_string(t[0]) + " over " +
                     std::to_string(int(t[1])) + " turns; this run asks for " + std::to_string(p.distill_weight) +
                     " over " + std::to_string(p.distill_turns)};
      for (int64_t e = 0; e < int64_t(r->epochs.size()) && 3 + 2 * e < t.size(0); ++e) {
        r->epochs[size_t(e)].ld = t[2 + 2 * e];
        r->epochs[size_t(e)].val_ld = t[3 + 2 * e];
      }
    } else if (p.distill_weight > 0) {
      return Error{path + ": checkpoint trained without distillation; this run asks for it"};
    }
  } catch (const c10::Error& e) {
    return Error{path + ": cannot read checkpoint: " + e.what_without_backtrace()};
  }
  return Status::Ok();
}

// A network that starts from a model file has bn_dense1 as the identity
// (import_model); in training, batch norm divides by the batch's own spread,
// which would undo the file's weights on the first step. Its scale and shift
// become the spread and mean of what it normalises on plain training views,
// and its moving statistics the same: the identity still, in both modes.
void fit_batch_norm(const Dataset& d, const std::vector<size_t>& views, const TrainParams& p, SegMapNet& net) {
  torch::NoGradGuard no_grad;
  net->eval();
  std::vector<size_t> sample;
  for (size_t k = 0; k < views.size() && sample.size() < 1024; ++k) sample.push_back(views[(k * 7919) % views.size()]);
  std::vector<torch::Tensor> parts;
  for (size_t b = 0; b < sample.size(); b += 64) {
    Batch batch = make_batch(d, sample, b, std::min(sample.size(), b + 64), {}, p.augment, nullptr, torch::kCPU);
    parts.push_back(net->features(batch.grids, batch.scales));
  }
  if (parts.empty()) return;
  const auto h = torch::cat(parts, 0);
  const auto mean = h.mean(0);
  const auto var = h.var(0, /*unbiased=*/false);
  auto& bn = net->bn_dense1;
  bn->running_mean.copy_(mean);
  bn->running_var.copy_(var);
  bn->weight.copy_(torch::sqrt(var + bn->options.eps()));
  bn->bias.copy_(mean);
}

// The views whose object is known (pure), split 70/30 by sequence.
void semantics_views(const Dataset& d, uint64_t seed, std::vector<size_t>* train, std::vector<size_t>* val) {
  std::mt19937_64 rng(seed + 7777);
  std::bernoulli_distribution to_val(0.3);
  uint32_t last_seq = UINT32_MAX;
  bool seq_val = false;
  for (size_t i = 0; i < d.observations.size(); ++i) {
    const auto& o = d.observations[i];
    if (o.object == 0 || o.semantic == dataset::kUnknownSemantic) continue;
    if (o.sequence != last_seq) { last_seq = o.sequence; seq_val = to_val(rng); }
    (seq_val ? val : train)->push_back(i);
  }
}

torch::Tensor semantic_labels(const Dataset& d, const std::vector<size_t>& idx, torch::Device device) {
  std::vector<int64_t> labels;
  for (size_t i : idx) labels.push_back(d.observations[i].semantic);
  return torch::tensor(labels, torch::kInt64).to(device);
}

// Fits the semantics head to descriptors xt with labels yt (Adam, ten times
// the training rate, p.semantics_epochs over minibatches of p.semantics_batch).
void fit_semantics(SemanticsNet& sem, const torch::Tensor& xt, const torch::Tensor& yt, const TrainParams& p,
                   torch::Device device, const std::function<void(const Progress&)>& progress) {
  torch::optim::Adam opt(sem->parameters(), torch::optim::AdamOptions(p.learning_rate * 10));
  const int64_t n = xt.size(0);
  for (int e = 0; e < p.semantics_epochs; ++e) {
    sem->train();
    auto perm = torch::randperm(n, torch::TensorOptions().dtype(torch::kInt64)).to(device);
    for (int64_t b = 0; b + 1 < n; b += p.semantics_batch) {
      auto ix = perm.slice(0, b, std::min(n, b + p.semantics_batch));
      opt.zero_grad();
      auto loss = torch::nn::functional::cross_entropy(sem->forward(xt.index_select(0, ix)), yt.index_select(0, ix));
      loss.backward();
      opt.step();
    }
    if (progress) progress({.phase = "semantics", .epoch = e + 1, .epochs = p.semantics_epochs});
  }
  sem->eval();
}

double semantics_accuracy(SemanticsNet& sem, const torch::Tensor& x, const torch::Tensor& y) {
  torch::NoGradGuard no_grad;
  return sem->forward(x).argmax(1).eq(y).to(torch::kFloat64).mean().item<double>();
}

// Trains the semantics head on frozen descriptors of un-augmented views.
void train_semantics(const Dataset& d, SegMapNet& net, SemanticsNet& sem, const TrainParams& p, torch::Device device,
                     TrainReport* report, const std::function<void(const Progress&)>& progress) {
  std::vector<size_t> train, val;
  semantics_views(d, p.seed, &train, &val);
  report->semantics_train = train.size();
  report->semantics_validation = val.size();
  if (train.empty()) return;
  auto descriptors = [&](const std::vector<size_t>& idx, torch::Tensor* x, torch::Tensor* y) {
    torch::NoGradGuard no_grad;
    net->eval();
    std::vector<torch::Tensor> parts;
    for (size_t b = 0; b < idx.size(); b += 64) {
      Batch batch = make_batch(d, idx, b, std::min(idx.size(), b + 64), {}, p.augment, nullptr, device);
      parts.push_back(net->encode(batch.grids, batch.scales));
    }
    *x = torch::cat(parts, 0);
    *y = semantic_labels(d, idx, device);
  };
  torch::Tensor xt, yt, xv, yv;
  descriptors(train, &xt, &yt);
  if (!val.empty()) descriptors(val, &xv, &yv);
  fit_semantics(sem, xt, yt, p, device, progress);
  report->semantics_train_accuracy = semantics_accuracy(sem, xt, yt);
  if (!val.empty()) report->semantics_validation_accuracy = semantics_accuracy(sem, xv, yv);
}

}  // namespace

const char* schedule_name(TrainParams::Schedule s) {
  switch (s) {
    case TrainParams::Schedule::constant: return "constant";
    case TrainParams::Schedule::cosine: return "cosine";
  }
  return "unknown";
}

bool parse_schedule(const std::string& name, TrainParams::Schedule* s) {
  for (auto c : {TrainParams::Schedule::constant, TrainParams::Schedule::cosine})
    if (name == schedule_name(c)) { *s = c; return true; }
  return false;
}

double cosine_rate(double rate, double m, double t) {
  return rate * (m + (1 - m) * 0.5 * (1 + std::cos(std::numbers::pi * std::clamp(t, 0.0, 1.0))));
}

double learning_rate_at(const TrainParams& p, int epoch, size_t step, size_t steps) {
  if (p.schedule == TrainParams::Schedule::constant) return p.learning_rate;
  const double t = (double(epoch) + double(step) / double(std::max<size_t>(1, steps))) / double(p.epochs);
  return cosine_rate(p.learning_rate, p.final_rate_fraction, t);
}

bool TrainParams::IsValid(std::string* error) const {
  if (descriptor_size < 1 || descriptor_size > 1024) { *error = "descriptor_size must be in 1..1024"; return false; }
  if (epochs < 1) { *error = "epochs must be at least 1"; return false; }
  if (batch < 2) { *error = "batch must be at least 2 (batch norm)"; return false; }
  if (!(learning_rate > 0)) { *error = "learning_rate must be positive"; return false; }
  if (!(final_rate_fraction > 0 && final_rate_fraction <= 1)) {
    *error = "final_rate_fraction must be in (0, 1]";
    return false;
  }
  if (!(alpha >= 0)) { *error = "alpha must be >= 0"; return false; }
  if (!(gamma > 0 && gamma < 1)) { *error = "gamma must be in (0, 1)"; return false; }
  if (!(validation_fraction >= 0 && validation_fraction < 1)) { *error = "validation_fraction must be in [0, 1)"; return false; }
  if (threads < 1) { *error = "threads must be at least 1"; return false; }
  if (standardization_views < 2) { *error = "standardization_views must be at least 2"; return false; }
  if (!(distill_weight >= 0)) { *error = "distill_weight must be >= 0"; return false; }
  if (distill_turns < 1 || distill_turns > kMaxTurns) {
    *error = "distill_turns must be in 1.." + std::to_string(kMaxTurns);
    return false;
  }
  if (distill_weight > 0 && autoencoder) { *error = "distillation is SegMap's, not the autoencoder's"; return false; }
  return augment.IsValid(error) && decoder.IsValid(error);
}

Result<TrainReport> train(const Dataset& data, const TrainParams& p, const std::string& out_dir, bool resume,
                          const std::function<void(const Progress&)>& progress) {
  std::string why;
  if (!p.IsValid(&why)) return Error{"train: " + why};
  std::error_code ec;
  std::filesystem::create_directories(out_dir, ec);
  if (ec) return Error{out_dir + ": " + ec.message()};

  const auto [classes, split] = draw_split(data, p);
  TrainReport report;
  report.classes = p.autoencoder ? 0 : classes.count;
  report.train_observations = split.train.size();
  report.validation_observations = split.validation.size();
  if (split.train.size() < static_cast<size_t>(p.batch))
    return Error{"train: only " + std::to_string(split.train.size()) + " training observations in classes of " +
                 std::to_string(p.min_class_size) + "+ views; need at least one batch of " + std::to_string(p.batch)};

  // glibc hands every buffer over 32 MiB back to the system at once, and
  // touching fresh pages is slow: libtorch's steps ran 5x slower
  // (../shared/docs/performance-notes.md; the same as MALLOC_MMAP_MAX_=0).
  // Nor may it trim the heap: a 1 GiB threshold still let a two-world
  // training set's steps give memory back and fault it in again (30 % of
  // the CPU time in the kernel); -1 turns trimming off (mallopt(3)).
  mallopt(M_MMAP_MAX, 0);
  mallopt(M_TRIM_THRESHOLD, -1);
  torch::manual_seed(p.seed);
  torch::set_num_threads(p.threads);
  const torch::Device device = torch::cuda::is_available() ? torch::kCUDA : torch::kCPU;
  report.device = device == torch::kCPU ? "cpu, " + std::to_string(p.threads) + " threads" : "cuda";
  SegMapNet net(p.descriptor_size, report.classes);
  SemanticsNet sem(p.descriptor_size);
  if (!p.from_model.empty() && !resume) {
    kernels::Model from;
    if (!kernels::load_model(p.from_model, &from, &why)) return Error{"train: " + why};
    if (!import_model(from, net.get(), sem.get(), &why)) return Error{"train: " + p.from_model + ": " + why};
    fit_batch_norm(data, split.train, p, net);
  }
  net->to(device);
  sem->to(device);
  torch::optim::Adam opt(net->parameters(), torch::optim::AdamOptions(p.learning_rate));
  const std::string checkpoint = out_dir + "/checkpoint.pt";
  if (resume) {
    if (Status s = load_checkpoint(checkpoint, net, opt, &report, p); !s) return Error{s.error()};
  }

  Distillation distill;
  if (p.distill_weight > 0) {
    // The target is one descriptor per view: dense1's dropout would make the
    // student's a different draw each step, and fitting those moved the plain
    // views' descriptors away from the target (test_train measured the one
    // pass's distance to the mean grow, 1.11 -> 2.08, with it, and fall to
    // 0.92 without).
    net->dropout_dense1->options.p(0.0);
    auto t = distillation(data, p, device);
    if (!t) return Error{t.error()};
    distill = std::move(*t);
  }

  const size_t steps = split.train.size() / p.batch;  // the last partial batch is dropped
  const auto run_start = std::chrono::steady_clock::now();
  const size_t steps_before = report.epochs.size() * steps;  // run before a resume: not timed here
  for (int epoch = static_cast<int>(report.epochs.size()); epoch < p.epochs; ++epoch) {
    const auto t0 = std::chrono::steady_clock::now();
    std::mt19937_64 rng(p.seed * 1000003 + epoch);  // per epoch: a resumed run draws the same samples
    std::vector<size_t> order = split.train;
    std::shuffle(order.begin(), order.end(), rng);
    net->train();
    EpochLog log;
    log.epoch = epoch + 1;
    double correct = 0;
    for (size_t s = 0; s < steps; ++s) {
      Batch b = make_batch(data, order, s * p.batch, (s + 1) * p.batch, classes.of_observation, p.augment, &rng, device);
      const double rate = learning_rate_at(p, epoch, s, steps);
      for (auto& group : opt.param_groups()) static_cast<torch::optim::AdamOptions&>(group.options()).lr(rate);
      opt.zero_grad();
      auto desc = net->encode(b.grids, b.scales);
      auto lr = weighted_bce(net->decode_logits(desc), b.grids.reshape({b.grids.size(0), -1}), p.gamma);
      auto loss = p.alpha * lr;
      if (distill.on()) {
        auto ld = distill.loss(desc, order, s * p.batch, (s + 1) * p.batch);
        loss = loss + p.distill_weight * ld;
        log.ld += ld.item<double>();
      }
      torch::Tensor lc;
      if (!p.autoencoder) {
        auto logits = net->classify(desc);
        lc = torch::nn::functional::cross_entropy(logits, b.labels);
        loss = loss + lc;
        correct += logits.argmax(1).eq(b.labels).sum().item<double>();
      }
      loss.backward();
      opt.step();
      log.loss += loss.item<double>();
      log.lr += lr.item<double>();
      if (lc.defined()) log.lc += lc.item<double>();
      if (progress) {
        const size_t done = size_t(epoch) * steps + s + 1, left = size_t(p.epochs) * steps - done;
        const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - run_start).count();
        progress({"train", epoch + 1, p.epochs, s + 1, steps, log.loss / double(s + 1),
                  correct / double((s + 1) * p.batch), elapsed / double(done - steps_before) * double(left)});
      }
    }
    log.loss /= double(steps);
    log.lr /= double(steps);
    log.lc /= double(steps);
    log.ld /= double(steps);
    log.accuracy = correct / double(steps * p.batch);

    // Validation: no augmentation, moving statistics, no dropout.
    {
      torch::NoGradGuard no_grad;
      net->eval();
      double val_correct = 0, val_lc = 0, val_lr = 0, val_ld = 0;
      size_t n = 0;
      for (size_t b0 = 0; b0 < split.validation.size(); b0 += p.batch) {
        const size_t b1 = std::min(split.validation.size(), b0 + p.batch);
        Batch b = make_batch(data, split.validation, b0, b1, classes.of_observation, p.augment, nullptr, device);
        auto desc = net->encode(b.grids, b.scales);
        const double m = double(b1 - b0);
        val_lr += m * weighted_bce(net->decode_logits(desc), b.grids.reshape({b.grids.size(0), -1}), p.gamma).item<double>();
        if (distill.on()) val_ld += m * distill.loss(desc, split.validation, b0, b1).item<double>();
        if (!p.autoencoder) {
          auto logits = net->classify(desc);
          val_lc += m * torch::nn::functional::cross_entropy(logits, b.labels).item<double>();
          val_correct += logits.argmax(1).eq(b.labels).sum().item<double>();
        }
        n += b1 - b0;
      }
      if (n > 0) {
        log.val_accuracy = val_correct / double(n);
        log.val_lc = val_lc / double(n);
        log.val_lr = val_lr / double(n);
        log.val_ld = val_ld / double(n);
      }
    }
    log.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    report.epochs.push_back(log);
    save_checkpoint(checkpoint, net, opt, report, p);
    if (Status s = write_file_atomically(out_dir + "/train.json", log_json(report, p)); !s) return Error{s.error()};
  }

  train_semantics(data, net, sem, p, device, &report, progress);

  net->to(torch::kCPU);
  sem->to(torch::kCPU);
  kernels::Model model = to_model(*net, p.autoencoder && report.semantics_train == 0 ? nullptr : sem.get());
  // int8 layers calibrated on plain training views.
  std::vector<kernels::SegmentGrid> calibration;
  std::vector<Eigen::Vector3f> scratch;
  for (size_t k = 0; k < split.train.size() && calibration.size() < static_cast<size_t>(p.calibration_samples); ++k) {
    const size_t i = split.train[(k * 7919) % split.train.size()];
    calibration.emplace_back();
    dataset::make_grid(data.observations[i].points, p.augment, nullptr, &scratch, &calibration.back());
  }
  kernels::quantize_model(&model, calibration);
  const std::vector<size_t> spread = dataset::spread_views(data, static_cast<size_t>(p.standardization_views));
  const std::vector<int> spread_classes =
      standardized_within_classes(p) ? dataset::classes_of(classes, spread) : std::vector<int>{};
  if (!kernels::standardize_descriptor(&model, dataset::spread_grids(data, spread), spread_classes, &why))
    return Error{"train: " + why};
  if (p.decoder.epochs > 0) {
    auto refined = refine_decoder(data, split.train, split.validation, &model, decoder_params(p), decoder_progress(progress));
    if (!refined) return Error{refined.error()};
    report.decoder = std::move(*refined);
  }
  if (!kernels::save_model(model, out_dir + "/model.segmapnn", &why)) return Error{why};
  if (Status s = write_file_atomically(out_dir + "/train.json", log_json(report, p)); !s) return Error{s.error()};
  return report;
}

Result<DecoderReport> refine_model_decoder(const Dataset& data, const TrainParams& p, const std::string& model_path,
                                           const std::string& out_dir,
                                           const std::function<void(const Progress&)>& progress) {
  std::string why;
  if (!p.IsValid(&why)) return Error{"train: " + why};
  if (p.decoder.epochs < 1) return Error{"train: refining a model's decoder needs decoder epochs >= 1"};
  kernels::Model model;
  if (!kernels::load_model(model_path, &model, &why)) return Error{why};
  std::error_code ec;
  std::filesystem::create_directories(out_dir, ec);
  if (ec) return Error{out_dir + ": " + ec.message()};
  const dataset::Split split = draw_split(data, p).split;
  const DecoderParams decoder = decoder_params(p);
  auto refined = refine_decoder(data, split.train, split.validation, &model, decoder, decoder_progress(progress));
  if (!refined) return Error{refined.error()};
  if (!kernels::save_model(model, out_dir + "/model.segmapnn", &why)) return Error{why};
  JsonWriter j;
  j.begin_object();
  j.key("model").value(model_path);
  j.key("classes_by").value(dataset::class_by_name(p.class_by));
  j.key("train_observations").value(static_cast<uint64_t>(split.train.size()));
  j.key("validation_observations").value(static_cast<uint64_t>(split.validation.size()));
  j.key("threads").value(decoder.threads);
  j.key("decoder");
  decoder_json(*refined, decoder, &j);
  j.end_object();
  if (Status s = write_file_atomically(out_dir + "/decoder.json", j.str() + "\n"); !s) return Error{s.error()};
  return refined;
}

Result<SemanticsReport> refine_model_semantics(const Dataset& data, const TrainParams& p, const std::string& model_path,
                                               const std::string& out_dir,
                                               const std::function<void(const Progress&)>& progress) {
  std::string why;
  if (!p.IsValid(&why)) return Error{"train: " + why};
  kernels::Model model;
  if (!kernels::load_model(model_path, &model, &why)) return Error{why};
  kernels::Isa isa;
  if (!kernels::select_isa(&isa, &why)) return Error{"train: " + why};
  torch::manual_seed(p.seed);
  torch::set_num_threads(p.threads);
  const torch::Device device = torch::cuda::is_available() ? torch::kCUDA : torch::kCPU;
  SemanticsReport report;
  std::vector<size_t> train, val;
  semantics_views(data, p.seed, &train, &val);
  report.train = train.size();
  report.validation = val.size();
  if (train.empty()) return Error{"train: no view of a known object in the dataset to train the semantics head on"};
  // Each view's descriptor as the product computes it.
  kernels::Network encoder(model);
  kernels::Workspace ws(encoder, 64);
  const int64_t dim = model.descriptor_size;
  auto describe = [&](const std::vector<size_t>& idx) {
    torch::Tensor x = torch::empty({static_cast<int64_t>(idx.size()), dim});
    std::vector<kernels::SegmentGrid> grids;
    std::vector<Eigen::Vector3f> scratch;
    for (size_t b0 = 0; b0 < idx.size(); b0 += 64) {
      const size_t b1 = std::min(idx.size(), b0 + 64);
      grids.resize(b1 - b0);
      for (size_t k = b0; k < b1; ++k) dataset::make_grid(data.observations[idx[k]].points, p.augment, nullptr, &scratch, &grids[k - b0]);
      encoder.describe(isa, kernels::Precision::kFp32, grids.data(), static_cast<int>(b1 - b0),
                       x.data_ptr<float>() + static_cast<int64_t>(b0) * dim, &ws);
    }
    return x.to(device);
  };
  const torch::Tensor xt = describe(train), yt = semantic_labels(data, train, device);
  SemanticsNet sem(static_cast<int>(dim));
  sem->to(device);
  fit_semantics(sem, xt, yt, p, device, progress);
  report.train_accuracy = semantics_accuracy(sem, xt, yt);
  if (!val.empty()) {
    const torch::Tensor xv = describe(val), yv = semantic_labels(data, val, device);
    report.validation_accuracy = semantics_accuracy(sem, xv, yv);
    torch::NoGradGuard no_grad;
    const torch::Tensor called = sem->forward(xv).argmax(1).to(torch::kCPU), truth = yv.to(torch::kCPU);
    for (int64_t i = 0; i < called.size(0); ++i)
      ++report.validation_confusion[static_cast<size_t>(truth[i].item<int64_t>())][static_cast<size_t>(called[i].item<int64_t>())];
  }
  sem->to(torch::kCPU);
  export_semantics(*sem, &model);
  std::error_code ec;
  std::filesystem::create_directories(out_dir, ec);
  if (ec) return Error{out_dir + ": " + ec.message()};
  if (!kernels::save_model(model, out_dir + "/model.segmapnn", &why)) return Error{why};
  JsonWriter j;
  j.begin_object();
  j.key("model").value(model_path).key("seed").value(static_cast<uint64_t>(p.seed)).key("epochs").value(p.semantics_epochs);
  j.key("train_views").value(static_cast<uint64_t>(report.train)).key("validation_views").value(static_cast<uint64_t>(report.validation));
  j.key("train_accuracy").value(report.train_accuracy).key("validation_accuracy").value(report.validation_accuracy);
  j.key("validation_confusion").begin_array();
  for (const auto& row : report.validation_confusion) j.array(row.begin(), row.end());
  j.end_array().end_object();
  if (Status s = write_file_atomically(out_dir + "/semantics.json", j.str() + "\n"); !s) return Error{s.error()};
  return report;
}

}  // namespace segmap::train
