#include "core/backend/pose_graph.hpp"

#include <ceres/ceres.h>
#include <ceres/manifold.h>

#include <algorithm>
#include <cmath>

#include "core/common/binary.hpp"

namespace segmap {

bool BackendParams::IsValid(std::string* error) const {
  for (double s : {odometry_sigma_translation_m, odometry_sigma_rotation_rad, closure_sigma_translation_m,
                   closure_sigma_rotation_rad})
    if (!(s > 0)) { *error = "backend: every sigma must be > 0"; return false; }
  if (!(cauchy_scale > 0)) { *error = "backend.cauchy_scale: must be > 0"; return false; }
  if (keyframe_stride < 1) { *error = "backend.keyframe_stride: must be >= 1"; return false; }
  if (max_iterations < 1) { *error = "backend.max_iterations: must be >= 1"; return false; }
  if (!(max_solver_time_s > 0)) { *error = "backend.max_solver_time_s: must be > 0"; return false; }
  return true;
}

namespace {

// Residual of a relative-pose measurement Z between poses A and B:
// [R_Z^T (R_A^T (t_B - t_A) - t_Z); 2 vec(q_Z^-1 q_A^-1 q_B)], whitened by the sigmas.
struct RelativePoseError {
  Eigen::Vector3d t_z;
  Eigen::Quaterniond q_z;
  Eigen::Matrix<double, 6, 1> inv_sigma;

  template <typename T>
  bool operator()(const T* ta, const T* qa, const T* tb, const T* qb, T* out) const {
    const Eigen::Map<const Eigen::Matrix<T, 3, 1>> pa(ta), pb(tb);
    const Eigen::Map<const Eigen::Quaternion<T>> ra(qa), rb(qb);
    const Eigen::Quaternion<T> ra_inv = ra.conjugate();
    const Eigen::Matrix<T, 3, 1> t_ab = ra_inv * (pb - pa);
    const Eigen::Quaternion<T> q_ab = ra_inv * rb;
    const Eigen::Quaternion<T> dq = q_z.template cast<T>().conjugate() * q_ab;
    Eigen::Map<Eigen::Matrix<T, 6, 1>> r(out);
    r.template head<3>() = q_z.template cast<T>().conjugate() * (t_ab - t_z.template cast<T>());
    r.template tail<3>() = T(2.0) * dq.vec();
    for (int i = 0; i < 6; ++i) r[i] *= T(inv_sigma[i]);
    return true;
  }
};

}  // namespace

void PoseGraph::set(Node& n, const Eigen::Isometry3d& T) {
  const Eigen::Quaterniond q = Eigen::Quaterniond(T.linear()).normalized();
  n.t[0] = T.translation().x(); n.t[1] = T.translation().y(); n.t[2] = T.translation().z();
  n.q[0] = q.x(); n.q[1] = q.y(); n.q[2] = q.z(); n.q[3] = q.w();
}

NodeId PoseGraph::add_keyframe(int robot, double time, const Eigen::Isometry3d& odometry) {
  auto& list = nodes_[robot];
  if (!parent_.count(robot)) parent_[robot] = robot;
  Node n{time, odometry, {}, {}};
  if (list.empty()) {
    set(n, odometry);
  } else {
    // Chain the new odometry increment onto the current estimate of the previous keyframe.
    const Eigen::Isometry3d prev_est = pose({robot, list.size() - 1});
    set(n, prev_est * (list.back().odometry.inverse() * odometry));
  }
  list.push_back(n);
  return {robot, list.size() - 1};
}

int PoseGraph::component(int robot) const {
  auto it = parent_.find(robot);
  if (it == parent_.end()) return robot;
  while (it->second != it->first) it = parent_.find(it->second);
  return it->first;
}

bool PoseGraph::add_closure(const Closure& c) {
  if (!nodes_.count(c.a.robot) || !nodes_.count(c.b.robot) || c.a.index >= nodes_[c.a.robot].size() ||
      c.b.index >= nodes_[c.b.robot].size())
    return false;
  const int ca = component(c.a.robot), cb = component(c.b.robot);
  if (ca != cb) {
    // First link of two components: the one with the larger root moves into the
    // other's frame through the closure (so robot 0's frame stays the world).
    const int keep = std::min(ca, cb), move = std::max(ca, cb);
    const Eigen::Isometry3d correction = move == cb ? (pose(c.a) * c.a_T_b) * pose(c.b).inverse()
                                                    : (pose(c.b) * c.a_T_b.inverse()) * pose(c.a).inverse();
    for (auto& [robot, list] : nodes_)
      if (component(robot) == move)
        for (size_t i = 0; i < list.size(); ++i) set(list[i], correction * pose({robot, i}));
    parent_[move] = keep;
  }
  closures_.push_back(c);
  return true;
}

Eigen::Isometry3d PoseGraph::pose(const NodeId& id) const {
  const Node& n = nodes_.at(id.robot).at(id.index);
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::Quaterniond(n.q[3], n.q[0], n.q[1], n.q[2]).normalized().toRotationMatrix();
  T.translation() = Eigen::Vector3d(n.t[0], n.t[1], n.t[2]);
  return T;
}

size_t PoseGraph::keyframes(int robot) const {
  auto it = nodes_.find(robot);
  return it == nodes_.end() ? 0 : it->second.size();
}

double PoseGraph::time(const NodeId& n) const { return nodes_.at(n.robot).at(n.index).time; }

NodeId PoseGraph::nearest(int robot, double t) const {
  const auto& list = nodes_.at(robot);
  auto it = std::lower_bound(list.begin(), list.end(), t, [](const Node& n, double v) { return n.time < v; });
  size_t i = static_cast<size_t>(it - list.begin());
  if (i == list.size()) i = list.size() - 1;
  if (i > 0 && std::abs(list[i - 1].time - t) < std::abs(list[i].time - t)) --i;
  return {robot, i};
}

std::map<int, std::vector<size_t>> PoseGraph::solved_keyframes() const {
  std::map<int, std::vector<size_t>> out;
  const size_t stride = static_cast<size_t>(params_.keyframe_stride);
  for (const auto& [robot, list] : nodes_) {
    auto& keep = out[robot];
    for (size_t i = 0; i < list.size(); i += stride) keep.push_back(i);
    if (!list.empty() && keep.back() != list.size() - 1) keep.push_back(list.size() - 1);
  }
  if (stride == 1) return out;
  for (const auto& c : closures_)
    for (const NodeId& n : {c.a, c.b}) out[n.robot].push_back(n.index);
  for (auto& [robot, keep] : out) {
    std::sort(keep.begin(), keep.end());
    keep.erase(std::unique(keep.begin(), keep.end()), keep.end());
  }
  return out;
}

void PoseGraph::interpolate(int robot, size_t a, size_t b) {
  auto& list = nodes_.at(robot);
  const Eigen::Isometry3d A = pose({robot, a}), B = pose({robot, b});
  const Eigen::Isometry3d a_inv = list[a].odometry.inverse(), b_inv = list[b].odometry.inverse();
  for (size_t i = a + 1; i < b; ++i) {
    const Eigen::Isometry3d from_a = A * (a_inv * list[i].odometry), from_b = B * (b_inv * list[i].odometry);
    const double s = static_cast<double>(i - a) / static_cast<double>(b - a);
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() = Eigen::Quaterniond(from_a.linear()).slerp(s, Eigen::Quaterniond(from_b.linear())).toRotationMatrix();
    T.translation() = (1 - s) * from_a.translation() + s * from_b.translation();
    set(list[i], T);
  }
}

void PoseGraph::optimise() {
  if (closures_.empty()) return;
  ceres::Problem::Options popts;
  popts.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  ceres::Problem problem(popts);
  ceres::EigenQuaternionManifold quaternion;
  auto add = [&](Node& a, Node& b, const Eigen::Isometry3d& z, double st, double sr, bool robust) {
    RelativePoseError e{z.translation(), Eigen::Quaterniond(z.linear()), {}};
    e.inv_sigma << 1 / st, 1 / st, 1 / st, 1 / sr, 1 / sr, 1 / sr;
    auto* cost = new ceres::AutoDiffCostFunction<RelativePoseError, 6, 3, 4, 3, 4>(new RelativePoseError(e));
    problem.AddResidualBlock(cost, robust ? new ceres::CauchyLoss(params_.cauchy_scale) : nullptr, a.t, a.q, b.t, b.q);
    problem.SetManifold(a.q, &quaternion);
    problem.SetManifold(b.q, &quaternion);
  };
  const auto solved = solved_keyframes();
  for (auto& [robot, list] : nodes_) {
    const auto& keep = solved.at(robot);
    for (size_t k = 1; k < keep.size(); ++k) {
      Node &a = list[keep[k - 1]], &b = list[keep[k]];
      const double grow = std::sqrt(static_cast<double>(keep[k] - keep[k - 1]));
      add(a, b, a.odometry.inverse() * b.odometry, params_.odometry_sigma_translation_m * grow,
          params_.odometry_sigma_rotation_rad * grow, false);
    }
  }
  for (const auto& c : closures_)
    add(nodes_[c.a.robot][c.a.index], nodes_[c.b.robot][c.b.index], c.a_T_b, params_.closure_sigma_translation_m,
        params_.closure_sigma_rotation_rad, true);
  // Gauge: the first keyframe of each component's root robot stays where it is.
  for (auto& [robot, list] : nodes_)
    if (component(robot) == robot && !list.empty() && problem.HasParameterBlock(list[0].t)) {
      problem.SetParameterBlockConstant(list[0].t);
      problem.SetParameterBlockConstant(list[0].q);
    }
  ceres::Solver::Options opts;
  opts.linear_solver_type = ceres::SPARSE_NORMAL_CHOLESKY;
  opts.max_num_iterations = params_.max_iterations;
  opts.max_solver_time_in_seconds = params_.max_solver_time_s;
  opts.num_threads = 1;
  ceres::Solver::Summary summary;
  ceres::Solve(opts, &problem, &summary);
  for (const auto& [robot, keep] : solved)
    for (size_t k = 1; k < keep.size(); ++k)
      if (keep[k] > keep[k - 1] + 1) interpolate(robot, keep[k - 1], keep[k]);
}

}  // namespace segmap

namespace segmap {

bool PoseGraph::adopt(const PoseGraph& o) {
  for (const auto& [robot, parent] : o.parent_)
    if (component(robot) != o.component(robot)) return false;
  for (auto& [robot, list] : nodes_) {
    auto it = o.nodes_.find(robot);
    if (it == o.nodes_.end()) continue;
    const auto& done = it->second;
    const size_t n = std::min(done.size(), list.size());
    for (size_t i = 0; i < n; ++i) {
      std::copy(done[i].t, done[i].t + 3, list[i].t);
      std::copy(done[i].q, done[i].q + 4, list[i].q);
    }
    for (size_t i = std::max<size_t>(n, 1); i < list.size(); ++i)
      set(list[i], pose({robot, i - 1}) * (list[i - 1].odometry.inverse() * list[i].odometry));
  }
  return true;
}

std::vector<int> PoseGraph::robots() const {
  std::vector<int> out;
  for (const auto& [r, list] : nodes_) out.push_back(r);
  return out;
}

namespace {
void put_iso(ByteWriter* w, const Eigen::Isometry3d& T) {
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 4; ++c) w->put(T.matrix()(r, c));
}
bool get_iso(ByteReader* rd, Eigen::Isometry3d* T, const char* what) {
  *T = Eigen::Isometry3d::Identity();
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 4; ++c)
      if (!rd->get(&T->matrix()(r, c), what)) return false;
  return true;
}
}  // namespace

void PoseGraph::serialize(ByteWriter* w) const {
  w->put(static_cast<uint32_t>(nodes_.size()));
  for (const auto& [robot, list] : nodes_) {
    w->put(static_cast<int32_t>(robot));
    w->put(static_cast<int32_t>(component(robot)));
    w->put(static_cast<uint32_t>(list.size()));
    for (const auto& n : list) {
      w->put(n.time);
      put_iso(w, n.odometry);
      w->put_bytes(n.t, sizeof n.t);
      w->put_bytes(n.q, sizeof n.q);
    }
  }
  w->put(static_cast<uint32_t>(closures_.size()));
  for (const auto& c : closures_) {
    w->put(static_cast<int32_t>(c.a.robot));
    w->put(static_cast<uint64_t>(c.a.index));
    w->put(static_cast<int32_t>(c.b.robot));
    w->put(static_cast<uint64_t>(c.b.index));
    put_iso(w, c.a_T_b);
  }
}

bool PoseGraph::deserialize(ByteReader* r) {
  nodes_.clear();
  closures_.clear();
  parent_.clear();
  uint32_t robots = 0;
  if (!r->get_count(&robots, 12, "robot count")) return false;
  for (uint32_t k = 0; k < robots; ++k) {
    int32_t robot, root;
    uint32_t n;
    if (!r->get(&robot, "robot id") || !r->get(&root, "robot component") || !r->get_count(&n, 8 + 96 + 56, "keyframe count"))
      return false;
    if (nodes_.count(robot)) return r->fail("robot " + std::to_string(robot) + " twice");
    parent_[robot] = root;
    auto& list = nodes_[robot];
    list.resize(n);
    for (auto& node : list) {
      if (!r->get(&node.time, "keyframe time") || !get_iso(r, &node.odometry, "keyframe odometry") ||
          !r->get_bytes(node.t, sizeof node.t, "keyframe translation") || !r->get_bytes(node.q, sizeof node.q, "keyframe rotation"))
        return false;
      const double qn = std::sqrt(node.q[0] * node.q[0] + node.q[1] * node.q[1] + node.q[2] * node.q[2] + node.q[3] * node.q[3]);
      if (!(std::abs(qn - 1.0) < 1e-3)) return r->fail("keyframe rotation is not a unit quaternion");
    }
  }
  for (const auto& [robot, root] : parent_) {
    if (!parent_.count(root)) return r->fail("robot " + std::to_string(robot) + " linked to unknown robot");
    // Each robot names its component's root, which must be its own root: a
    // cycle here would make component() loop forever (found by fuzz_map).
    if (parent_.at(root) != root)
      return r->fail("robot " + std::to_string(robot) + "'s component root " + std::to_string(root) + " is not a root");
  }
  uint32_t closures = 0;
  if (!r->get_count(&closures, 24 + 96, "closure count")) return false;
  for (uint32_t k = 0; k < closures; ++k) {
    int32_t ra, rb;
    uint64_t ia, ib;
    Closure c;
    if (!r->get(&ra, "closure") || !r->get(&ia, "closure") || !r->get(&rb, "closure") || !r->get(&ib, "closure") ||
        !get_iso(r, &c.a_T_b, "closure pose"))
      return false;
    c.a = {ra, static_cast<size_t>(ia)};
    c.b = {rb, static_cast<size_t>(ib)};
    if (!nodes_.count(ra) || !nodes_.count(rb) || ia >= nodes_[ra].size() || ib >= nodes_[rb].size())
      return r->fail("closure between unknown keyframes");
    closures_.push_back(c);
  }
  return true;
}

}  // namespace segmap
