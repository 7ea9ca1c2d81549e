#include "core/odometry/icp_odometry.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <cmath>

namespace segmap {
namespace {

uint64_t pack(int x, int y, int z) {
  return (static_cast<uint64_t>(x & 0x1FFFFF)) | (static_cast<uint64_t>(y & 0x1FFFFF) << 21) |
         (static_cast<uint64_t>(z & 0x1FFFFF) << 42);
}

// One point per voxel of size `v` (the first that falls in it).
void downsample(const std::vector<Eigen::Vector3f>& in, double v, FlatHashMap* seen, std::vector<Eigen::Vector3f>* out) {
  out->clear();
  seen->clear();
  const float inv = static_cast<float>(1.0 / v);
  for (const auto& p : in) {
    const uint64_t k = pack(static_cast<int>(std::floor(p.x() * inv)), static_cast<int>(std::floor(p.y() * inv)),
                            static_cast<int>(std::floor(p.z() * inv)));
    if (seen->find(k) != FlatHashMap::kMissing) continue;
    seen->insert(k, 0);
    out->push_back(p);
  }
}

// The nearest rotation (through the unit quaternion). Poses are products of
// products; without this the constant-velocity prediction T * (T'^-1 T), whose
// inverse assumes an orthonormal matrix, amplifies rounding ~2.4x per scan
// until the "rotation" scales points (seen: 4 % after 60 scans).
Eigen::Isometry3d rigid(const Eigen::Isometry3d& T) {
  Eigen::Isometry3d out = T;
  out.linear() = Eigen::Quaterniond(T.linear()).normalized().toRotationMatrix();
  return out;
}

// SE(3) exponential of a small twist (translation, rotation vector).
Eigen::Isometry3d exp_se3(const Eigen::Matrix<double, 6, 1>& dx) {
  const Eigen::Vector3d w = dx.tail<3>(), v = dx.head<3>();
  const double theta = w.norm();
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  Eigen::Matrix3d W;
  W << 0, -w.z(), w.y(), w.z(), 0, -w.x(), -w.y(), w.x(), 0;
  Eigen::Matrix3d V = Eigen::Matrix3d::Identity();
  if (theta > 1e-10) {
    T.linear() = Eigen::AngleAxisd(theta, w / theta).toRotationMatrix();
    V += (1 - std::cos(theta)) / (theta * theta) * W + (theta - std::sin(theta)) / (theta * theta * theta) * W * W;
  } else {
    V += 0.5 * W;
  }
  T.translation() = V * v;
  return T;
}

}  // namespace

bool IcpOdometryParams::IsValid(std::string* error) const {
  if (!(max_range_m > min_range_m && min_range_m >= 0)) { *error = "max_range_m must exceed min_range_m >= 0"; return false; }
  if (!(voxel_size_m > 0.05 && voxel_size_m < 10)) { *error = "voxel_size_m must be in (0.05, 10)"; return false; }
  if (max_points_per_voxel < 1 || max_points_per_voxel > 32) { *error = "max_points_per_voxel must be in 1..32"; return false; }
  if (!(initial_threshold_m > 0)) { *error = "initial_threshold_m must be positive"; return false; }
  if (!(min_motion_m >= 0)) { *error = "min_motion_m must be >= 0"; return false; }
  if (max_iterations < 1) { *error = "max_iterations must be at least 1"; return false; }
  if (!(convergence > 0)) { *error = "convergence must be positive"; return false; }
  return true;
}

IcpOdometry::IcpOdometry(const IcpOdometryParams& params) : params_(params) {}

uint64_t IcpOdometry::key_of(const Eigen::Vector3f& p) const {
  const float inv = static_cast<float>(1.0 / params_.voxel_size_m);
  return pack(static_cast<int>(std::floor(p.x() * inv)), static_cast<int>(std::floor(p.y() * inv)),
              static_cast<int>(std::floor(p.z() * inv)));
}

void IcpOdometry::add_to_map(const std::vector<Eigen::Vector3f>& world) {
  ++map_stamp_;
  for (const auto& p : world) {
    const uint64_t k = key_of(p);
    uint32_t i = index_.find(k);
    if (i == FlatHashMap::kMissing) {
      if (!free_.empty()) {
        i = free_.back();
        free_.pop_back();
        voxels_[i].count = 0;
        voxel_keys_[i] = k;
      } else {
        i = static_cast<uint32_t>(voxels_.size());
        voxels_.emplace_back();
        voxel_keys_.push_back(k);
      }
      index_.insert(k, i);
    }
    Voxel& v = voxels_[i];
    if (v.count < params_.max_points_per_voxel) {
      v.points[v.count++] = p;
      ++map_points_;
    }
  }
}

void IcpOdometry::remove_far_voxels(const Eigen::Vector3d& centre) {
  const float r2 = static_cast<float>(params_.max_range_m * params_.max_range_m);
  const Eigen::Vector3f c = centre.cast<float>();
  for (uint32_t i = 0; i < voxels_.size(); ++i) {
    Voxel& v = voxels_[i];
    if (v.count == 0 || (v.points[0] - c).squaredNorm() <= r2) continue;
    index_.erase(voxel_keys_[i]);
    map_points_ -= static_cast<size_t>(v.count);
    v.count = 0;
    free_.push_back(i);
  }
}

bool IcpOdometry::nearest(const Eigen::Vector3f& p, float max_d2, Eigen::Vector3f* q, float* d2,
                          uint32_t* voxel) const {
  const float size = static_cast<float>(params_.voxel_size_m), inv = 1.0f / size;
  const int c[3] = {static_cast<int>(std::floor(p.x() * inv)), static_cast<int>(std::floor(p.y() * inv)),
                    static_cast<int>(std::floor(p.z() * inv))};
  // Squared distance from p to the voxel faces below (index 0) and above (2)
  // along each axis: a neighbour voxel no nearer than the best so far (or the
  // correspondence threshold) is skipped without being looked up.
  float gap[3][3];
  for (int a = 0; a < 3; ++a) {
    const float lo = p[a] - static_cast<float>(c[a]) * size, hi = static_cast<float>(c[a] + 1) * size - p[a];
    gap[a][0] = lo * lo;
    gap[a][1] = 0.0f;
    gap[a][2] = hi * hi;
  }
  // The centre first: it usually holds the nearest point, which then prunes the rest.
  static constexpr int kOrder[3] = {0, -1, 1};
  float best = max_d2;
  bool found = false;
  for (int dx : kOrder)
    for (int dy : kOrder)
      for (int dz : kOrder) {
        if (gap[0][dx + 1] + gap[1][dy + 1] + gap[2][dz + 1] > best) continue;
        const uint32_t i = index_.find(pack(c[0] + dx, c[1] + dy, c[2] + dz));
        if (i == FlatHashMap::kMissing) continue;
        const Voxel& v = voxels_[i];
        for (int k = 0; k < v.count; ++k) {
          const float d = (v.points[k] - p).squaredNorm();
          if (d <= best) { best = d; *q = v.points[k]; *voxel = i; found = true; }
        }
      }
  *d2 = best;
  return found;
}

const IcpOdometry::Voxel& IcpOdometry::with_normal(uint32_t i) {
  Voxel& v = voxels_[i];
  if (v.normal_stamp == map_stamp_) return v;
  v.normal_stamp = map_stamp_;
  v.planar = false;
  const float inv = static_cast<float>(1.0 / params_.voxel_size_m);
  const Eigen::Vector3f c = v.points[0] * inv;
  const int cx = static_cast<int>(std::floor(c.x())), cy = static_cast<int>(std::floor(c.y())),
            cz = static_cast<int>(std::floor(c.z()));
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  Eigen::Matrix3d outer = Eigen::Matrix3d::Zero();
  int n = 0;
  for (int dx = -1; dx <= 1; ++dx)
    for (int dy = -1; dy <= 1; ++dy)
      for (int dz = -1; dz <= 1; ++dz) {
        const uint32_t j = index_.find(pack(cx + dx, cy + dy, cz + dz));
        if (j == FlatHashMap::kMissing) continue;
        const Voxel& w = voxels_[j];
        for (int k = 0; k < w.count; ++k) {
          const Eigen::Vector3d p = (w.points[k] - v.points[0]).cast<double>();
          sum += p;
          outer += p * p.transpose();
          ++n;
        }
      }
  if (n < 8) return v;
  const Eigen::Vector3d mean = sum / n;
  const Eigen::Matrix3d cov = outer / n - mean * mean.transpose();
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(cov);
  const Eigen::Vector3d l = es.eigenvalues();  // ascending
  // Planar: thin across, spread along two directions.
  v.planar = l(0) < 0.1 * l(1) && l(1) > 1e-4;
  v.normal = es.eigenvectors().col(0).cast<float>();
  return v;
}

double IcpOdometry::adaptive_threshold() const {
  if (model_samples_ == 0) return params_.initial_threshold_m;
  // Capped: one bad registration (a large rotation error counts 2 r sin(a/2))
  // would otherwise widen the threshold until every point matches anything.
  return std::min(params_.initial_threshold_m, std::sqrt(model_sse_ / static_cast<double>(model_samples_)));
}

// The scan-to-map registration step in KISS-ICP's order: predict, preprocess,
// voxelize, align, update the map.
const IcpFrame& IcpOdometry::register_frame(const PointCloud& scan) {
  frame_ = IcpFrame{};
  const Eigen::Isometry3d prediction = predict();
  preprocess(scan);
  if (cropped_.size() < params_.min_points)
    return skip(prediction, std::to_string(cropped_.size()) + " returns in range (fewer than " +
                                std::to_string(params_.min_points) + ")");
  voxelize();
  if (map_points_ == 0) return update(poses_.empty() ? Eigen::Isometry3d::Identity() : poses_.back(), false);
  const double sigma = adaptive_threshold();
  frame_.threshold_m = 3.0 * sigma;
  Eigen::Isometry3d T = prediction;
  bool ok = align(&T, sigma);
  // Few correspondences: the prediction was off by more than the threshold
  // (a sudden turn). Once more from the prediction with a wider threshold,
  // then refined with the learned one.
  if (!ok || frame_.correspondences < source_.size() / 2) {
    T = prediction;
    ok = align(&T, 3.0 * sigma) && align(&T, sigma);
  }
  if (!ok)
    return skip(prediction, "registration failed (" + std::to_string(frame_.correspondences) + " correspondences within " +
                                std::to_string(frame_.threshold_m) + " m)");
  if (!T.matrix().allFinite()) return skip(prediction, "registration diverged");
  T = rigid(T);
  learn_threshold(prediction, T);
  return update(T, true);
}

// Constant velocity: the last motion, once more.
Eigen::Isometry3d IcpOdometry::predict() const {
  const size_t n = poses_.size();
  const Eigen::Isometry3d last = n > 0 ? poses_[n - 1] : Eigen::Isometry3d::Identity();
  const Eigen::Isometry3d motion = n > 1 ? poses_[n - 2].inverse() * last : Eigen::Isometry3d::Identity();
  return rigid(last * motion);
}

void IcpOdometry::preprocess(const PointCloud& scan) {
  cropped_.clear();
  const float lo2 = static_cast<float>(params_.min_range_m * params_.min_range_m);
  const float hi2 = static_cast<float>(params_.max_range_m * params_.max_range_m);
  for (size_t i = 0; i < scan.size(); ++i) {
    const Eigen::Vector3f p = scan.point(i);
    const float r2 = p.squaredNorm();
    if (p.allFinite() && r2 >= lo2 && r2 <= hi2) cropped_.push_back(p);
  }
}

void IcpOdometry::voxelize() {
  FlatHashMap seen(1 << 15);
  downsample(cropped_, 0.5 * params_.voxel_size_m, &seen, &frame_points_);  // what enters the map
  downsample(frame_points_, 1.5 * params_.voxel_size_m, &seen, &source_);   // what is registered
  frame_.source_points = source_.size();
}

// Gauss-Newton from T with correspondences within 3 sigma and the robust
// kernel at sigma / 3 (KISS-ICP's choice). False when it cannot be solved.
bool IcpOdometry::align(Eigen::Isometry3d* T, double sigma) {
  const float max_d2 = static_cast<float>(9.0 * sigma * sigma);
  const double kernel = sigma / 3.0;
  moved_.resize(source_.size());
  for (size_t i = 0; i < source_.size(); ++i) moved_[i] = (*T * source_[i].cast<double>()).cast<float>();
  for (frame_.iterations = 1; frame_.iterations <= params_.max_iterations; ++frame_.iterations) {
    Eigen::Matrix<double, 6, 6> H = Eigen::Matrix<double, 6, 6>::Zero();
    Eigen::Matrix<double, 6, 1> g = Eigen::Matrix<double, 6, 1>::Zero();
    size_t used = 0;
    for (const auto& p : moved_) {
      Eigen::Vector3f q;
      float d2;
      uint32_t voxel = 0;
      if (!nearest(p, max_d2, &q, &d2, &voxel)) continue;
      const Eigen::Vector3d pd = p.cast<double>();
      Eigen::Vector3d r = pd - q.cast<double>();
      // d(p + w x p + t)/d[t, w] = [I, -[p]x]
      Eigen::Matrix<double, 3, 6> J;
      J.leftCols<3>().setIdentity();
      J.rightCols<3>() << 0, pd.z(), -pd.y(), -pd.z(), 0, pd.x(), pd.y(), -pd.x(), 0;
      const Voxel& v = with_normal(voxel);
      if (v.planar) {  // only the part along the normal counts
        const Eigen::Matrix3d P = v.normal.cast<double>() * v.normal.cast<double>().transpose();
        r = P * r;
        J = P * J;
      }
      const double w = kernel * kernel / std::pow(kernel + r.squaredNorm(), 2);  // Geman-McClure
      H.noalias() += w * J.transpose() * J;
      g.noalias() += w * J.transpose() * r;
      ++used;
    }
    frame_.correspondences = used;
    if (used < 6) return false;
    // Damped (Levenberg-Marquardt): along directions no residual
    // constrains, the step stays at the prediction instead of following
    // noise through a near-singular system.
    H.diagonal() += 1e-3 * H.diagonal() + Eigen::Matrix<double, 6, 1>::Constant(1e-9 * H.trace());
    const Eigen::Matrix<double, 6, 1> dx = H.ldlt().solve(-g);
    if (!dx.allFinite()) return false;
    const Eigen::Isometry3d step = exp_se3(dx);
    *T = step * *T;
    for (auto& p : moved_) p = (step * p.cast<double>()).cast<float>();
    if (dx.norm() < params_.convergence) break;
  }
  return T->matrix().allFinite();
}

// Learns the threshold from how far the prediction was off.
void IcpOdometry::learn_threshold(const Eigen::Isometry3d& prediction, const Eigen::Isometry3d& T) {
  const Eigen::Isometry3d error = prediction.inverse() * T;
  const double angle = Eigen::AngleAxisd(error.linear()).angle();
  const double model_error = error.translation().norm() + 2.0 * params_.max_range_m * std::sin(0.5 * angle);
  if (model_error > params_.min_motion_m) {
    model_sse_ += model_error * model_error;
    ++model_samples_;
  }
}

const IcpFrame& IcpOdometry::update(const Eigen::Isometry3d& T, bool trim) {
  moved_.clear();
  for (const auto& p : frame_points_) moved_.push_back((T * p.cast<double>()).cast<float>());
  add_to_map(moved_);
  if (trim) remove_far_voxels(T.translation());
  frame_.registered = true;
  frame_.pose = T;
  poses_.push_back(T);
  return frame_;
}

const IcpFrame& IcpOdometry::skip(const Eigen::Isometry3d& prediction, std::string why) {
  frame_.skipped_because = std::move(why);
  frame_.pose = prediction;
  poses_.push_back(prediction);
  ++skipped_;
  return frame_;
}

}  // namespace segmap
