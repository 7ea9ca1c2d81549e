#include "tools/sim/route.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <filesystem>

#include <Eigen/Geometry>

#include "core/io/kitti.hpp"
#include "core/io/trajectory.hpp"
#include "core/io/text_lines.hpp"

namespace segmap::sim {

Route loop_route(int frames, double laps) {
  Route r;
  r.name = "loop:" + std::to_string(frames);
  if (laps != 1.25) r.name += ":" + std::to_string(laps);
  constexpr double kStep = 0.8;  // m per frame: 8 m/s at 10 Hz
  const double perimeter = std::max(150.0, frames * kStep / laps);
  // Rounded rectangle with 2:1 sides and 15 m corner radius.
  const double rc = 15.0;
  const double straight = perimeter - 2 * M_PI * rc;
  const double a = straight * 2.0 / 6.0, b = straight / 6.0;  // straight parts along x and y
  const double lens[8] = {a, M_PI / 2 * rc, b, M_PI / 2 * rc, a, M_PI / 2 * rc, b, M_PI / 2 * rc};
  for (int i = 0; i < frames; ++i) {
    double s = std::fmod(i * kStep, perimeter);
    RouteSample p;
    p.time = 0.1 * i;
    Eigen::Vector2d start(-a / 2, -b / 2 - rc);
    double heading = 0.0;
    for (int k = 0; k < 8; ++k) {
      const double len = lens[k];
      const double u = std::min(s, len);
      if (k % 2 == 0) {
        const Eigen::Vector2d dir(std::cos(heading), std::sin(heading));
        if (s <= len) { p.xy = start + u * dir; p.yaw = heading; break; }
        start += len * dir;
      } else {
        const Eigen::Vector2d centre = start + rc * Eigen::Vector2d(-std::sin(heading), std::cos(heading));
        const double ang = heading - M_PI / 2 + u / rc;
        if (s <= len) {
          p.xy = centre + rc * Eigen::Vector2d(std::cos(ang), std::sin(ang));
          p.yaw = heading + u / rc;
          break;
        }
        heading += M_PI / 2;
        start = centre + rc * Eigen::Vector2d(std::cos(heading - M_PI / 2), std::sin(heading - M_PI / 2));
      }
      s -= len;
    }
    r.samples.push_back(p);
  }
  return r;
}

Result<Route> load_route(const std::string& spec) {
  if (spec.rfind("loop:", 0) == 0) {
    int n = 0;
    double laps = 1.25;
    const std::string rest = spec.substr(5);
    const size_t colon = rest.find(':');
    const std::string num = rest.substr(0, colon);
    auto [p, ec] = std::from_chars(num.data(), num.data() + num.size(), n);
    bool ok = ec == std::errc() && p == num.data() + num.size() && n >= 2 && n <= 1000000;
    if (ok && colon != std::string::npos) {
      const std::string l = rest.substr(colon + 1);
      auto [q, ec2] = std::from_chars(l.data(), l.data() + l.size(), laps);
      ok = ec2 == std::errc() && q == l.data() + l.size() && laps >= 0.1 && laps <= 1000;
    }
    if (!ok) return Error{"route '" + spec + "': expected loop:N or loop:N:LAPS (N frames >= 2, laps in [0.1, 1000])"};
    return loop_route(n, laps);
  }
  auto lines = io::read_number_lines(spec);
  if (!lines) return Error{lines.error()};
  if (lines->empty()) return Error{spec + ": no poses"};
  Route r;
  r.name = spec;
  const size_t width = lines->front().values.size();
  if (width == 12) {
    auto poses = io::read_kitti_poses(spec);
    if (!poses) return Error{poses.error()};
    Eigen::Matrix3d M;  // vehicle -> camera axes
    M << 0, -1, 0, 0, 0, -1, 1, 0, 0;
    std::vector<double> times;
    const std::filesystem::path path(spec);
    const auto times_file = path.parent_path() / (path.stem().string() + "_times.txt");
    if (std::filesystem::exists(times_file)) {
      auto t = io::read_kitti_times(times_file.string());
      if (!t) return Error{t.error()};
      times = *t;
    }
    for (size_t i = 0; i < poses->size(); ++i) {
      const Eigen::Matrix3d R = M.transpose() * (*poses)[i].linear() * M;
      const Eigen::Vector3d t = M.transpose() * (*poses)[i].translation();
      RouteSample s;
      s.xy = t.head<2>();
      s.yaw = std::atan2(R(1, 0), R(0, 0));
      s.time = i < times.size() ? times[i] - times.front() : 0.1 * static_cast<double>(i);
      r.samples.push_back(s);
    }
    return r;
  }
  if (width == 8) {
    auto tum = io::read_tum_trajectory(spec);
    if (!tum) return Error{tum.error()};
    for (const auto& p : *tum) {
      RouteSample s;
      s.xy = p.pose.translation().head<2>();
      const Eigen::Matrix3d R = p.pose.linear();
      s.yaw = std::atan2(R(1, 0), R(0, 0));
      s.time = p.time - tum->front().time;
      r.samples.push_back(s);
    }
    return r;
  }
  return Error{spec + ":" + std::to_string(lines->front().line) + ": " + std::to_string(width) +
               " numbers: neither a KITTI pose (12) nor a TUM pose (8)"};
}

Route resample_route(const Route& route, double rate_hz) {
  const auto& in = route.samples;
  if (in.size() < 2 || !(rate_hz > 0)) return route;
  const double span = in.back().time - in.front().time;
  const double interval = span / static_cast<double>(in.size() - 1);
  if (std::abs(interval * rate_hz - 1.0) < 0.1) return route;
  Route out{route.name + " at " + std::to_string(static_cast<int>(std::lround(rate_hz))) + " Hz", {}};
  size_t j = 0;
  for (size_t k = 0;; ++k) {
    const double t = in.front().time + static_cast<double>(k) / rate_hz;
    if (t > in.back().time + 1e-9) break;
    while (j + 2 < in.size() && in[j + 1].time < t) ++j;
    const RouteSample& a = in[j];
    const RouteSample& b = in[j + 1];
    const double w = b.time > a.time ? std::clamp((t - a.time) / (b.time - a.time), 0.0, 1.0) : 0.0;
    const double dyaw = std::remainder(b.yaw - a.yaw, 2 * M_PI);
    out.samples.push_back({a.xy + w * (b.xy - a.xy), std::remainder(a.yaw + w * dyaw, 2 * M_PI), t - in.front().time});
  }
  return out;
}

}  // namespace segmap::sim
