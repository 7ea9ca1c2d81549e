#pragma once
// Refinement of a model's decoder on its frozen descriptor: after the joint
// training (L = Lc + 200 Lr) and the export, the decoder alone is trained
// further on L_r, reading the descriptor exactly as the kernels compute it
// (standardised, as the product decodes it). The encoder, the semantics head
// and the int8 layers are not touched, so the descriptor, retrieval and
// semantics stay bit for bit the same; only the reconstruction changes.
// Why: on a CPU the joint run stops long before its decoder has converged
// (the reference trains 256 GPU epochs), and a step of the decoder alone on
// descriptors from the sparse kernels costs a fraction of a joint step.
#include <functional>
#include <string>
#include <vector>

#include "segmap/kernels/model.hpp"
#include "tools/dataset/augment.hpp"
#include "tools/dataset/dataset.hpp"

namespace segmap::train {

struct DecoderParams {
  int epochs = 0;                 // 0: the decoder of the joint training, as the reference ships it
  int batch = 64;
  double learning_rate = 3e-3;    // Adam, falling by a cosine to 1 % of it over the epochs (1e-3, 3e-4: worse)
  double final_rate_fraction = 0.01;
  double gamma = 0.9;             // L_r's weight of occupied voxels (reference)
  // The plain views, as the product describes and decodes them, or augmented
  // ones (the joint training's augmentation, described afresh by the kernels
  // each epoch). Plain reconstructs the evaluation world better: 0.899 vs 0.883
  // after 5 epochs from 1e-3 on the shipped model (segmap eval on the evaluation world).
  bool augment = false;
  dataset::AugmentParams augmentation;
  int threads = 2;                // libtorch threads
  uint64_t seed = 1;
  bool IsValid(std::string* error) const;
};

struct DecoderEpochLog {
  int epoch = 0;
  double seconds = 0, rate = 0;
  double lr = 0;      // training L_r
  double val_lr = 0;  // validation L_r (plain views)
};

struct DecoderReport {
  double start_val_lr = 0;  // the decoder as it came
  std::vector<DecoderEpochLog> epochs;
};

struct DecoderProgress {
  int epoch = 0, epochs = 0;
  size_t step = 0, steps = 0;
  double lr = 0;
};

// Trains `model`'s decoder layers (dec_dense, deconv1..3) on the views `train`
// of `data` and validates on `validation` each epoch; the model keeps the
// epoch of the lowest validation L_r (the start included: a refinement never
// makes the decoder worse on the validation views).
Result<DecoderReport> refine_decoder(const dataset::Dataset& data, const std::vector<size_t>& train,
                                     const std::vector<size_t>& validation, kernels::Model* model,
                                     const DecoderParams& params,
                                     const std::function<void(const DecoderProgress&)>& progress);

}  // namespace segmap::train
