#include "core/pipeline/batch.hpp"

#include <algorithm>

#include "core/description/turns.hpp"

namespace segmap {

void make_batch(const FrameResult& r, const FrontEnd& fe, int robot, const StampedPose& odometry,
                const Describer& d, SegmentBatch* out) {
  out->robot = robot;
  out->time = odometry.time;
  out->odometry = odometry.pose;
  out->merges = r.events.merges;
  out->retired = r.events.retired;
  out->described.clear();
  std::vector<kernels::SegmentGrid> grids, turned;
  int turns = 1;  // the front end turns every view of a frame alike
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
    if (d.network) {
      grids.push_back(v.grid);
      turns = 1 + static_cast<int>(v.turned.size());
      turned.insert(turned.end(), v.turned.begin(), v.turned.end());
    }
  }
  if (d.network && !grids.empty()) {
    const int n = static_cast<int>(grids.size()), D = d.network->descriptor_size();
    std::vector<float> desc(static_cast<size_t>(n) * D), aligned(static_cast<size_t>(n) * D),
        logits(static_cast<size_t>(n) * kernels::kSemanticClasses);
    describe_turn_mean(*d.network, d.isa, d.precision, grids.data(), turned.data(), n, turns, desc.data(),
                       d.workspace, aligned.data());
    // The semantics head and the decoder read the view as aligned (turns.hpp).
    d.network->classify(aligned.data(), n, logits.data());
    for (int i = 0; i < n; ++i) {
      auto& o = out->described[static_cast<size_t>(i)];
      o.descriptor.assign(desc.begin() + i * D, desc.begin() + (i + 1) * D);
      if (turns > 1) o.aligned_descriptor.assign(aligned.begin() + i * D, aligned.begin() + (i + 1) * D);
      const float* l = logits.data() + i * kernels::kSemanticClasses;
      o.semantic = static_cast<int>(std::max_element(l, l + kernels::kSemanticClasses) - l);
    }
  }
}

}  // namespace segmap
