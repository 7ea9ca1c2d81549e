#include "tools/train/decoder.hpp"

#include <algorithm>
#include <chrono>
#include <random>

#include "segmap/kernels/inference.hpp"
#include "tools/train/export.hpp"
#include "tools/train/net.hpp"
#include "tools/train/trainer.hpp"

namespace segmap::train {
namespace {

struct DecoderBatch {
  torch::Tensor descriptors, targets;  // N x D, N x kGridVoxels (occupancy 0/1)
};

// The decoder's inputs and targets for views idx[b0, b1): each view's grid
// (augmented when rng is given) and its descriptor as the kernels compute it.
class Inputs {
 public:
  Inputs(const dataset::Dataset& d, const kernels::Model& m, kernels::Isa isa, int batch,
         const dataset::AugmentParams& augment)
      : data_(d), encoder_(m), ws_(encoder_, batch), isa_(isa), augment_(augment) {}

  // The plain views `views` described once: make() then reads them from
  // here (a fifth of an epoch's time went to describing them again).
  void keep_plain(const std::vector<size_t>& views) {
    row_of_.assign(data_.observations.size(), -1);
    kept_descriptors_.resize(views.size() * size_t(encoder_.descriptor_size()));
    kept_occupancy_.resize(views.size() * size_t(kernels::kGridVoxels));
    for (size_t b0 = 0; b0 < views.size(); b0 += size_t(ws_.max_batch())) {
      const size_t b1 = std::min(views.size(), b0 + size_t(ws_.max_batch()));
      const int n = static_cast<int>(b1 - b0);
      grids_.resize(n);
      for (int k = 0; k < n; ++k) dataset::make_grid(data_.observations[views[b0 + k]].points, augment_, nullptr, &scratch_, &grids_[k]);
      encoder_.describe(isa_, kernels::Precision::kFp32, grids_.data(), n,
                        kept_descriptors_.data() + b0 * size_t(encoder_.descriptor_size()), &ws_);
      for (int k = 0; k < n; ++k) {
        row_of_[views[b0 + k]] = static_cast<int64_t>(b0 + k);
        std::copy(grids_[k].occupancy.begin(), grids_[k].occupancy.end(),
                  kept_occupancy_.begin() + (b0 + k) * size_t(kernels::kGridVoxels));
      }
    }
  }

  DecoderBatch make(const std::vector<size_t>& idx, size_t b0, size_t b1, std::mt19937_64* rng, torch::Device device) {
    const int n = static_cast<int>(b1 - b0);
    if (rng == nullptr && all_kept(idx, b0, b1)) {
      const int64_t dim = encoder_.descriptor_size();
      return batch(n, device, [&](int k) {
        const int64_t row = row_of_[idx[b0 + k]];
        return std::pair{kept_descriptors_.data() + row * dim, kept_occupancy_.data() + row * kernels::kGridVoxels};
      });
    }
    grids_.resize(n);
    for (int k = 0; k < n; ++k) dataset::make_grid(data_.observations[idx[b0 + k]].points, augment_, rng, &scratch_, &grids_[k]);
    fresh_descriptors_.resize(size_t(n) * size_t(encoder_.descriptor_size()));
    encoder_.describe(isa_, kernels::Precision::kFp32, grids_.data(), n, fresh_descriptors_.data(), &ws_);
    return batch(n, device, [&](int k) {
      return std::pair{fresh_descriptors_.data() + int64_t(k) * encoder_.descriptor_size(), grids_[k].occupancy.data()};
    });
  }

 private:
  bool all_kept(const std::vector<size_t>& idx, size_t b0, size_t b1) const {
    if (row_of_.empty()) return false;
    for (size_t k = b0; k < b1; ++k)
      if (row_of_[idx[k]] < 0) return false;
    return true;
  }

  // The tensors of n views, view k's descriptor and occupancy given by rows(k).
  template <typename Rows>
  DecoderBatch batch(int n, torch::Device device, const Rows& rows) const {
    const int64_t dim = encoder_.descriptor_size();
    DecoderBatch b;
    b.descriptors = torch::empty({n, dim});
    b.targets = torch::empty({n, kernels::kGridVoxels});
    float* d = b.descriptors.data_ptr<float>();
    float* t = b.targets.data_ptr<float>();
    for (int k = 0; k < n; ++k) {
      const auto [descriptor, occupancy] = rows(k);
      std::copy_n(descriptor, dim, d + k * dim);
      std::copy_n(occupancy, kernels::kGridVoxels, t + int64_t(k) * kernels::kGridVoxels);
    }
    if (device != torch::kCPU) {
      b.descriptors = b.descriptors.to(device);
      b.targets = b.targets.to(device);
    }
    return b;
  }

  const dataset::Dataset& data_;
  kernels::Network encoder_;
  kernels::Workspace ws_;
  kernels::Isa isa_;
  dataset::AugmentParams augment_;
  std::vector<kernels::SegmentGrid> grids_;
  std::vector<Eigen::Vector3f> scratch_;
  std::vector<float> fresh_descriptors_;
  std::vector<int64_t> row_of_;  // per observation: its row in the kept views, or -1
  std::vector<float> kept_descriptors_;
  std::vector<uint8_t> kept_occupancy_;
};

}  // namespace

bool DecoderParams::IsValid(std::string* error) const {
  if (epochs < 0) { *error = "decoder epochs must be >= 0"; return false; }
  if (batch < 1) { *error = "decoder batch must be at least 1"; return false; }
  if (!(learning_rate > 0)) { *error = "decoder learning rate must be positive"; return false; }
  if (!(final_rate_fraction > 0 && final_rate_fraction <= 1)) {
    *error = "decoder final_rate_fraction must be in (0, 1]";
    return false;
  }
  if (!(gamma > 0 && gamma < 1)) { *error = "decoder gamma must be in (0, 1)"; return false; }
  if (threads < 1) { *error = "threads must be at least 1"; return false; }
  return augmentation.IsValid(error);
}

Result<DecoderReport> refine_decoder(const dataset::Dataset& data, const std::vector<size_t>& train,
                                     const std::vector<size_t>& validation, kernels::Model* model,
                                     const DecoderParams& p,
                                     const std::function<void(const DecoderProgress&)>& progress) {
  std::string why;
  if (!p.IsValid(&why)) return Error{"refine decoder: " + why};
  if (!kernels::validate(*model, &why)) return Error{"refine decoder: " + why};
  if (train.size() < static_cast<size_t>(p.batch))
    return Error{"refine decoder: " + std::to_string(train.size()) + " training views, fewer than one batch of " +
                 std::to_string(p.batch)};
  kernels::Isa isa;
  if (!kernels::select_isa(&isa, &why)) return Error{"refine decoder: " + why};
  torch::set_num_threads(p.threads);
  const torch::Device device = torch::cuda::is_available() ? torch::kCUDA : torch::kCPU;

  SegMapNet net(model->descriptor_size, 0);  // only its decoder is read and trained
  import_decoder(*model, net.get());
  net->to(device);
  std::vector<torch::Tensor> parameters = net->dec_dense->parameters();
  for (auto* l : {&net->deconv1, &net->deconv2, &net->deconv3})
    for (auto& t : (*l)->parameters()) parameters.push_back(t);
  torch::optim::Adam opt(parameters, torch::optim::AdamOptions(p.learning_rate));
  // Its own copy of the model: the kept decoder is written into *model as training goes.
  Inputs inputs(data, *model, isa, p.batch, p.augmentation);
  {
    // Plain views are the same every epoch: described once (validation's always plain).
    std::vector<size_t> plain = validation;
    if (!p.augment) plain.insert(plain.end(), train.begin(), train.end());
    inputs.keep_plain(plain);
  }

  auto validation_lr = [&] {
    torch::NoGradGuard no_grad;
    double sum = 0;
    for (size_t b0 = 0; b0 < validation.size(); b0 += p.batch) {
      const size_t b1 = std::min(validation.size(), b0 + p.batch);
      DecoderBatch b = inputs.make(validation, b0, b1, nullptr, device);
      sum += double(b1 - b0) * weighted_bce(net->decode_logits(b.descriptors), b.targets, p.gamma).item<double>();
    }
    return validation.empty() ? 0.0 : sum / double(validation.size());
  };

  DecoderReport report;
  report.start_val_lr = validation_lr();
  double best = report.start_val_lr;
  const size_t steps = train.size() / p.batch;
  for (int epoch = 0; epoch < p.epochs; ++epoch) {
    const auto t0 = std::chrono::steady_clock::now();
    std::mt19937_64 rng(p.seed * 1000003 + epoch + 0xdec0de);
    std::vector<size_t> order = train;
    std::shuffle(order.begin(), order.end(), rng);
    DecoderEpochLog log;
    log.epoch = epoch + 1;
    log.rate = cosine_rate(p.learning_rate, p.final_rate_fraction, double(epoch) / p.epochs);
    for (size_t s = 0; s < steps; ++s) {
      DecoderBatch b = inputs.make(order, s * p.batch, (s + 1) * p.batch, p.augment ? &rng : nullptr, device);
      const double rate = cosine_rate(p.learning_rate, p.final_rate_fraction, (epoch + double(s) / steps) / p.epochs);
      for (auto& group : opt.param_groups()) static_cast<torch::optim::AdamOptions&>(group.options()).lr(rate);
      opt.zero_grad();
      auto lr = weighted_bce(net->decode_logits(b.descriptors), b.targets, p.gamma);
      lr.backward();
      opt.step();
      log.lr += lr.item<double>();
      if (progress) progress({epoch + 1, p.epochs, s + 1, steps, log.lr / double(s + 1)});
    }
    log.lr /= double(steps);
    log.val_lr = validation_lr();
    log.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    report.epochs.push_back(log);
    // Without validation views every epoch counts as better: the last is kept.
    if (validation.empty() || log.val_lr < best) {
      best = log.val_lr;
      export_decoder(*net, model);  // copies to the CPU
    }
  }
  return report;
}

}  // namespace segmap::train
