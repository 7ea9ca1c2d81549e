#pragma once
// A view's descriptor as the mean over turns about z. The network is trained
// on views turned at random after the alignment (reference §6.2) but is not
// exactly invariant to the turn: describing a view at `turns` evenly spread
// turns (2πk/turns, k = 0 … turns-1; turn 0 is the view as aligned) and
// averaging moves the descriptor towards what an invariant one would be, at
// `turns` times the encoder's cost. The standardisation folded into a model is
// affine, so the mean of standardised descriptors is the standardised mean.
// A map's descriptors must all come from one model; turn counts may differ
// (descriptor_identity.hpp: views of different counts match each other).
#include <vector>

#include <Eigen/Core>

#include "segmap/kernels/inference.hpp"

namespace segmap {

constexpr int kMaxTurns = 32;

// The turn (radians) of turn k of `turns`.
float turn_angle(int k, int turns);

// The network inputs of turns 1 … turns-1 of a view (turn 0 is the grid of
// preprocess_segment without a turn), appended to `out`.
void append_turned_grids(const std::vector<Eigen::Vector3f>& points, int turns,
                         std::vector<kernels::SegmentGrid>* out);

// Descriptors of `views` views as the mean over their turns: `grids` holds
// each view's turn 0, `turned` its turns 1 … turns-1 (view-major, views ×
// (turns-1)). out: views × descriptor size. turns = 1 is the plain describe.
// `aligned` (optional, views × descriptor size) receives the descriptors of
// turn 0 alone: the decoder reconstructs a view from that one (the mean over
// turns decodes to a blur of the turned shapes: docs/training.md, "Turns"),
// and the semantics head reads it as it was trained to.
void describe_turn_mean(const kernels::Network& net, kernels::Isa isa, kernels::Precision precision,
                        const kernels::SegmentGrid* grids, const kernels::SegmentGrid* turned, int views, int turns,
                        float* out, kernels::Workspace* ws, float* aligned = nullptr);

}  // namespace segmap
