#pragma once
// The options of 'segmap train', shared by the CLI (which runs segmap-train
// from beside itself) and segmap-train (which does the work).
#include <vector>

#include "tools/segmap/cli.hpp"

namespace segmap::train {

inline const char* kTrainSynopsis =
    "train DATASET --out DIR [--epochs N] [--descriptor D] [--autoencoder] [--resume] [--threads T] [--seed S]\n"
    "      [--learning-rate R] [--schedule constant|cosine] [--classes object|segment]\n"
    "      [--decoder-epochs N [--decoder-learning-rate R] [--decoder-gamma G] [--decoder-augment] [--decoder-of MODEL]]\n"
    "      [--semantics-of MODEL [--semantics-epochs N]]\n"
    "      [--distill-weight W [--distill-turns N] [--distill-from MODEL]]";
inline const char* kTrainSummary =
    "Train the SegMap descriptor (L = Lc + 200 Lr, Adam 1e-4, augmentation) on a 'segmap dataset' file, then\n"
    "its semantics head; writes DIR/checkpoint.pt every epoch (--resume continues), DIR/train.json and\n"
    "DIR/model.segmapnn (batch norm folded, int8 layers calibrated). --decoder-epochs then trains the decoder\n"
    "alone on the frozen descriptor (descriptor and semantics unchanged); with --decoder-of only that, on MODEL.\n"
    "--semantics-of trains MODEL's semantics head alone, afresh, on its frozen descriptor (all else unchanged).\n"
    "--distill-weight adds W times the distance of each augmented view's descriptor to the --from (or\n"
    "--distill-from) model's mean over N turns of the plain view: one pass learns the mean's invariance.\n"
    "Needs the optional libtorch build.";

inline std::vector<cli::OptionSpec> train_options() {
  return {{"--out", true, "output folder (checkpoint, log, model)"},
          {"--epochs", true, "epochs (default 30)", cli::Kind::kInteger, 1},
          {"--descriptor", true, "descriptor size (default 64)", cli::Kind::kInteger, 1, 4096},
          {"--batch", true, "batch size (default 64)", cli::Kind::kInteger, 1},
          {"--autoencoder", false, "the AE baseline: reconstruction loss only"},
          {"--resume", false, "continue from DIR/checkpoint.pt"},
          {"--from", true, "start from this model file's weights (e.g. models/segmap64.segmapnn): fine-tune it on DATASET"},
          {"--threads", true, "CPU threads (default 2)", cli::Kind::kInteger, 1, 256},
          {"--seed", true, "seed (default 1)", cli::Kind::kInteger, 0},
          {"--semantics-epochs", true, "epochs of the semantics head (default 60)", cli::Kind::kInteger, 0},
          {"--learning-rate", true, "Adam's learning rate (default 1e-4, the reference's)", cli::Kind::kNumber, 0},
          {"--classes", true, "object (default: a ground-truth object, all passes and parts) or segment (the reference's: a segment and those it overlaps)"},
          {"--schedule", true, "constant (default, the reference) or cosine: from the rate down to 1 % of it over the epochs"},
          {"--decoder-epochs", true, "then train the decoder alone on the frozen descriptor for N epochs (default 0)",
           cli::Kind::kInteger, 0},
          {"--decoder-learning-rate", true, "its Adam rate, falling by a cosine to 1 % (default 3e-3)", cli::Kind::kNumber, 0},
          {"--decoder-gamma", true, "its L_r weight of occupied voxels (default 0.9, the reference's)", cli::Kind::kNumber, 0, 1},
          {"--decoder-augment", false, "its views augmented as the joint training's (default: plain, as decoded at run time)"},
          {"--decoder-of", true, "refine the decoder of this model file only (same DATASET, --classes and --seed as its training)"},
          {"--semantics-of", true, "train the semantics head of this model file only, on DATASET's views of known objects"},
          {"--distill-weight", true, "weight of the distance to the teacher's mean over turns (default 0: none)", cli::Kind::kNumber, 0},
          {"--distill-turns", true, "the teacher's turns (default 8)", cli::Kind::kInteger, 1, 32},
          {"--distill-from", true, "the teacher model file (default: the --from model)"}};
}

}  // namespace segmap::train
