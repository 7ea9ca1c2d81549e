#include "core/pipeline/batch.hpp"

#include <algorithm>

namespace segmap {

void make_batch(const FrameResult& r, const FrontEnd& fe, int robot, const StampedPose& odometry,
                const Describer& d, SegmentBatch* out) {
  out->robot = robot;
  out->time = odometry.time;
  out->odometry = odometry.pose;
  out->merges = r.events.merges;
  out->retired = r.events.retired;
  out->described.clear();
  std::vector<kernels::SegmentGrid> grids;
  for (const auto& v : r.described) {
    const Segment* seg = fe.history().find(v.id);
    if (!seg || v.view_index >= seg->views.size()) continue;
    const SegmentView& view = seg->views[v.view_index];
    SegmentObservation o;
    o.id = v.id;
    o.centroid = view.centroid;
    o.points = view.num_points;
    o.alignment = view.alignment;
    // A spread-out sample of the view's points for refinement (every k-th).
    const size_t step = std::max<size_t>(1, view.points.size() / 256);
    for (size_t k = 0; k < view.points.size(); k += step) o.sample.push_back(view.points[k]);
    if (!d.network) o.descriptor.assign(view.eigen.begin(), view.eigen.end());
    out->described.push_back(std::move(o));
    if (d.network) grids.push_back(v.grid);
  }
  if (d.network && !grids.empty()) {
    const int n = static_cast<int>(grids.size()), D = d.network->descriptor_size();
    std::vector<float> desc(static_cast<size_t>(n) * D), logits(static_cast<size_t>(n) * kernels::kSemanticClasses);
    d.network->describe(d.isa, d.precision, grids.data(), n, desc.data(), d.workspace);
    d.network->classify(desc.data(), n, logits.data());
    for (int i = 0; i < n; ++i) {
      auto& o = out->described[static_cast<size_t>(i)];
      o.descriptor.assign(desc.begin() + i * D, desc.begin() + (i + 1) * D);
      const float* l = logits.data() + i * kernels::kSemanticClasses;
      o.semantic = static_cast<int>(std::max_element(l, l + kernels::kSemanticClasses) - l);
    }
  }
}

}  // namespace segmap
