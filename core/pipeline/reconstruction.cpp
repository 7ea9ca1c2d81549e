#include "core/pipeline/reconstruction.hpp"

namespace segmap {

std::array<uint8_t, 3> semantic_colour(int semantic) {
  switch (semantic) {
    case 1: return {220, 40, 40};    // vehicle
    case 2: return {60, 110, 230};   // building
    default: return {120, 170, 90};  // other
  }
}

Result<io::PlyPoints> reconstruct_map(const Localizer& localizer, const kernels::Network& net, float threshold,
                                      ReconstructionStats* stats) {
  kernels::Isa isa = kernels::Isa::kScalar;
  std::string why;
  if (!kernels::select_isa(&isa, &why)) return Error{why};
  const auto segments = localizer.decodable();
  ReconstructionStats st;
  st.skipped = localizer.map().size() - segments.size();
  io::PlyPoints out;
  kernels::Workspace ws(net, 1);
  std::vector<float> prob(kernels::kGridVoxels);
  std::vector<Eigen::Vector3f> pts;
  for (const auto& s : segments) {
    if (static_cast<int>(s.descriptor->size()) != net.descriptor_size())
      return Error{"the map's descriptors have " + std::to_string(s.descriptor->size()) + " values, the model decodes " +
                   std::to_string(net.descriptor_size()) + " (was the map built with this model's cnn descriptor?)"};
    net.decode(isa, s.descriptor->data(), 1, prob.data(), &ws);
    decoded_points(s.alignment, prob.data(), threshold, &pts);
    const auto colour = semantic_colour(s.semantic);
    for (const auto& p : pts) {
      out.positions.push_back(s.world_T_odometry * p);
      out.colours.push_back(colour);
      out.labels.push_back(static_cast<uint32_t>(s.id));
    }
    ++st.segments;
  }
  st.points = out.positions.size();
  if (stats) *stats = st;
  return out;
}

}  // namespace segmap
