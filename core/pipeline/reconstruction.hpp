#pragma once
// The map decoded back into points (reference §11): every map segment's
// descriptor through the decoder, voxels with probability >= threshold
// mapped back through the segment's alignment into the world frame (where
// the pose graph puts it now), coloured by semantic class. Shared by
// `segmap reconstruct` and the daemon's export.
#include <array>

#include "core/common/result.hpp"
#include "core/io/ply.hpp"
#include "core/pipeline/localizer.hpp"
#include "segmap/kernels/inference.hpp"

namespace segmap {

// Colours of the semantic classes: other, vehicle, building.
std::array<uint8_t, 3> semantic_colour(int semantic);

struct ReconstructionStats {
  size_t segments = 0, skipped = 0, points = 0;
};

// Labels of the PLY = segment ids. Fails when the map's descriptors are not
// the network's (eigen features, or another descriptor size).
Result<io::PlyPoints> reconstruct_map(const Localizer& localizer, const kernels::Network& net, float threshold,
                                      ReconstructionStats* stats);

}  // namespace segmap
