#pragma once
// Training of the descriptor (reference §7.3, §7.4): L = Lc + alpha * Lr with
// Adam, augmentation on every sample, validation each epoch, a checkpoint
// after each epoch (resumable), then the semantics head on the frozen
// descriptor, then export to the kernels' model file (batch norm folded,
// int8 layers calibrated on training samples, the descriptor standardised).
#include <array>
#include <functional>
#include <string>
#include <vector>

#include "segmap/kernels/model.hpp"
#include "tools/dataset/augment.hpp"
#include "tools/dataset/dataset.hpp"
#include "tools/train/decoder.hpp"

namespace segmap::train {

struct TrainParams {
  int descriptor_size = 64;         // 16, 32, 64, 128 in the paper
  bool autoencoder = false;         // the AE baseline: L = Lr only, no classes
  int epochs = 30;
  int batch = 64;                   // reference: 64
  double learning_rate = 1e-4;      // Adam (reference)
  // How the rate moves over the run: kept (the reference), or a cosine from
  // learning_rate down to learning_rate * final_rate_fraction over all steps
  // of all epochs (so a cosine run's length is part of its shape).
  enum class Schedule { constant, cosine };
  Schedule schedule = Schedule::constant;
  double final_rate_fraction = 0.01;
  double alpha = 200.0;             // weight of Lr (reference)
  double gamma = 0.9;               // weight of occupied voxels in Lr (reference)
  double validation_fraction = 0.3; // sequences (not the largest of a class) to validation
  size_t min_class_size = 2;
  // What one class of Lc is: a ground-truth object (every pass; all of a
  // building's facades), or the reference's segment joined with the segments
  // it overlaps (dataset::ClassBy).
  dataset::ClassBy class_by = dataset::ClassBy::object;
  int semantics_epochs = 60;
  int semantics_batch = 16;
  int calibration_samples = 200;    // int8 calibration grids (training observations)
  // Plain views (spread over the whole training set) whose descriptors give the
  // mean and spread that the exported model standardises by
  // (kernels::standardize_descriptor): SegMap's spread within its classes, the
  // autoencoder's over all views.
  int standardization_views = static_cast<int>(dataset::kStandardizationViews);
  int threads = 2;                  // libtorch intra-op threads (CPU)
  // Start from this model file's weights (encoder, decoder, semantics head;
  // train::import_model) instead of random ones: fine-tuning the shipped
  // model on a user's data. Empty: random. Ignored on resume (the checkpoint).
  std::string from_model;
  uint64_t seed = 1;
  // Distillation towards a mean over turns (docs/training.md, "One pass"):
  // with distill_weight > 0, L gains distill_weight * Ld, where Ld is the mean
  // squared difference, in the standardised descriptor of the model file
  // distill_from, between the descriptor of a training view as augmented
  // (turned at random) and that model's descriptor of the plain view as the
  // mean over distill_turns turns. One pass then learns to give what the
  // teacher gives in distill_turns. Empty distill_from: from_model.
  double distill_weight = 0;
  int distill_turns = 8;
  std::string distill_from;
  dataset::AugmentParams augment;
  // After the export, the decoder alone trained further on the frozen
  // descriptor (decoder.hpp); epochs 0 (the default) ships the joint decoder.
  // It runs on this run's threads and seed (its own are not read).
  DecoderParams decoder;
  bool IsValid(std::string* error) const;
};

// A cosine from `rate` at t = 0 down to rate * final_fraction at t = 1 (t clamped).
double cosine_rate(double rate, double final_fraction, double t);
// The rate of step `step` of `steps` per epoch in epoch `epoch` (from 0).
double learning_rate_at(const TrainParams& p, int epoch, size_t step, size_t steps);
const char* schedule_name(TrainParams::Schedule s);
bool parse_schedule(const std::string& name, TrainParams::Schedule* s);  // false: not a schedule's name

struct EpochLog {
  int epoch = 0;
  double seconds = 0;
  double loss = 0, lc = 0, lr = 0, accuracy = 0;          // training, with augmentation and dropout
  double val_lc = 0, val_lr = 0, val_accuracy = 0;        // validation, plain
  double ld = 0, val_ld = 0;                              // distillation (0 without)
};

struct TrainReport {
  size_t train_observations = 0, validation_observations = 0;
  int classes = 0;
  std::vector<EpochLog> epochs;
  double semantics_train_accuracy = 0, semantics_validation_accuracy = 0;
  size_t semantics_train = 0, semantics_validation = 0;
  DecoderReport decoder;  // empty epochs: not refined
  std::string device;
};

struct Progress {
  std::string phase;  // "train", "validate", "semantics"
  int epoch = 0, epochs = 0;
  size_t step = 0, steps = 0;
  double loss = 0, accuracy = 0;
  // Seconds the training steps still to run need at this run's pace so far
  // (validation included once an epoch is done; the semantics head and
  // export not): the same recipe ran 2.6-3x longer on one 2-core machine
  // than on another.
  double seconds_left = 0;
};

// Trains into `out_dir`: checkpoint.pt (after every epoch), train.json (the
// log so far), and at the end model.segmapnn. With `resume`, continues from
// out_dir/checkpoint.pt (same dataset and parameters expected; checked).
Result<TrainReport> train(const dataset::Dataset& data, const TrainParams& params, const std::string& out_dir,
                          bool resume, const std::function<void(const Progress&)>& progress);

// Only the decoder refinement (p.decoder) of an exported model file: the
// classes and the training/validation split are drawn again from `data` and
// `p` as train() draws them, so with the dataset, --classes and --seed of the
// model's training the validation views are ones it never trained on. Writes
// out_dir/model.segmapnn (the input's encoder, semantics head and int8 layers
// unchanged) and out_dir/decoder.json (the log).
Result<DecoderReport> refine_model_decoder(const dataset::Dataset& data, const TrainParams& p,
                                           const std::string& model_path, const std::string& out_dir,
                                           const std::function<void(const Progress&)>& progress);

// Only the semantics head of an exported model file, trained afresh on its
// frozen descriptor as the kernels compute it (fp32, standardised): the views
// of `data` whose object is known, split 70/30 by sequence as train() splits
// them, p.semantics_epochs from p.seed. The encoder, decoder and int8 layers
// stay as they are, so descriptors, retrieval and reconstruction stay bit for
// bit the same. Writes out_dir/model.segmapnn and out_dir/semantics.json.
struct SemanticsReport {
  size_t train = 0, validation = 0;
  double train_accuracy = 0, validation_accuracy = 0;
  std::array<std::array<uint64_t, 3>, 3> validation_confusion{};  // [truth][called]: other, vehicle, building
};
Result<SemanticsReport> refine_model_semantics(const dataset::Dataset& data, const TrainParams& p,
                                               const std::string& model_path, const std::string& out_dir,
                                               const std::function<void(const Progress&)>& progress);

}  // namespace segmap::train
