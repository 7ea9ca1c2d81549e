#pragma once
// From the trained libtorch modules to the kernels' model (docs/model-format.md):
// each layer transposed into the kernels' layout, bn_dense1 (moving
// statistics) folded into the descriptor layer, the training-only heads
// (bn_descriptor, classes) dropped.
#include "segmap/kernels/model.hpp"
#include "tools/train/net.hpp"

namespace segmap::train {

// `semantics` may be null: the semantics head is then all zeros (every
// segment "other"), as for a model exported before that head is trained.
kernels::Model to_model(SegMapNetImpl& net, SemanticsNetImpl* semantics);

// The decoder layers (dec_dense, deconv1..3) alone, both ways: from the
// network into a model, and from a model back into the network (the inverse
// transposes), so that a shipped model's decoder can be trained further.
void export_decoder(SegMapNetImpl& net, kernels::Model* m);
void import_decoder(const kernels::Model& m, SegMapNetImpl* net);
// The semantics head into a model (the head reads the descriptor as the
// model's kernels compute it).
void export_semantics(SemanticsNetImpl& semantics, kernels::Model* m);

// A whole model file back into the networks, so that training starts from it
// (segmap train --from): the encoder, the decoder and the semantics head take
// its weights; bn_dense1 becomes the identity (its statistics are in the
// file's descriptor layer); the file's standardisation is unfolded from the
// decoder and the semantics head, which take the raw descriptor here. The
// class head is the dataset's and stays as it is. False when the file's
// shapes are not the network's.
bool import_model(const kernels::Model& m, SegMapNetImpl* net, SemanticsNetImpl* semantics, std::string* error);

}  // namespace segmap::train
