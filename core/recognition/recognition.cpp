#include "core/recognition/recognition.hpp"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <numeric>

namespace segmap {

bool RecognizerParams::IsValid(std::string* error) const {
  if (!(resolution_m > 0)) { *error = "recognition.resolution_m: must be > 0"; return false; }
  if (min_cluster_size < 3) { *error = "recognition.min_cluster_size: must be >= 3 (a rigid transform)"; return false; }
  if (!(local_map_radius_m > 0)) { *error = "recognition.local_map_radius_m: must be > 0"; return false; }
  if (!(max_consistency_distance_for_caching_m > 0)) {
    *error = "recognition.max_consistency_distance_for_caching_m: must be > 0";
    return false;
  }
  return true;
}

namespace {
// Consistent, and not claiming that one segment corresponds to two.
bool compatible(const Match& a, const Match& b, float resolution) {
  return a.source != b.source && a.target != b.target && consistency_distance(a, b) <= resolution;
}
}  // namespace

float consistency_distance(const Match& a, const Match& b) {
  return std::abs((a.source_centroid - b.source_centroid).norm() - (a.target_centroid - b.target_centroid).norm());
}

Eigen::Isometry3d estimate_transform(const std::vector<Match>& matches) {
  Eigen::Matrix3Xd src(3, matches.size()), dst(3, matches.size());
  for (size_t i = 0; i < matches.size(); ++i) {
    src.col(static_cast<Eigen::Index>(i)) = matches[i].source_centroid.cast<double>();
    dst.col(static_cast<Eigen::Index>(i)) = matches[i].target_centroid.cast<double>();
  }
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  if (matches.size() >= 3) T.matrix() = Eigen::umeyama(src, dst, false);
  return T;
}

// ---- Maximum clique ----
namespace {

struct CliqueSearch {
  const ConsistencyGraph& g;
  std::vector<std::vector<uint32_t>> sorted;  // for adjacency tests
  std::vector<int> degree;                    // current (core decomposition) degree
  std::vector<uint32_t> record;

  bool adjacent(uint32_t a, uint32_t b) const { return std::binary_search(sorted[a].begin(), sorted[a].end(), b); }

  int search(std::vector<uint32_t> subset, int size, int best) {
    if (subset.empty()) {
      if (size > best) {
        record.clear();
        return size;
      }
      return best;
    }
    while (!subset.empty() && size + static_cast<int>(subset.size()) > best) {
      const uint32_t w = subset.back();
      subset.pop_back();
      std::vector<uint32_t> next;
      for (uint32_t u : subset)
        if (adjacent(w, u) && degree[u] >= best) next.push_back(u);
      const int r = search(std::move(next), size + 1, best);
      if (r > best) {
        best = r;
        record.push_back(w);
      }
    }
    return best;
  }
};

}  // namespace

std::vector<uint32_t> find_maximum_clique(const ConsistencyGraph& graph, size_t min_size) {
  const size_t n = graph.adjacency.size();
  if (n == 0 || min_size == 0) return {};
  CliqueSearch cs{graph, {}, {}, {}};
  cs.sorted = graph.adjacency;
  for (auto& a : cs.sorted) std::sort(a.begin(), a.end());
  cs.degree.resize(n);
  int max_degree = 0;
  for (size_t v = 0; v < n; ++v) {
    cs.degree[v] = static_cast<int>(graph.adjacency[v].size());
    max_degree = std::max(max_degree, cs.degree[v]);
  }
  // Bin sort by degree, ties in vertex order (Batagelj-Zaversnik).
  std::vector<int> bin(static_cast<size_t>(max_degree) + 2, 0), pos(n);
  std::vector<uint32_t> vert(n);
  for (size_t v = 0; v < n; ++v) ++bin[cs.degree[v]];
  for (int d = 0, start = 0; d <= max_degree; ++d) {
    const int count = bin[d];
    bin[d] = start;
    start += count;
  }
  for (uint32_t v = 0; v < n; ++v) {
    pos[v] = bin[cs.degree[v]]++;
    vert[pos[v]] = v;
  }
  for (int d = max_degree; d >= 1; --d) bin[d] = bin[d - 1];
  bin[0] = 0;

  int best = static_cast<int>(min_size) - 1;
  std::vector<uint32_t> clique;
  for (size_t i = 0; i < n; ++i) {
    const uint32_t v = vert[i];
    const int d = cs.degree[v];
    if (d >= best) {
      std::vector<uint32_t> candidates;
      for (uint32_t u : graph.adjacency[v])
        if (pos[u] > static_cast<int>(i) && cs.degree[u] >= best) candidates.push_back(u);
      cs.record.clear();
      const int r = cs.search(std::move(candidates), 1, best);
      if (r > best) {
        best = r;
        clique = cs.record;
        clique.push_back(v);
      }
    }
    // Remove v: neighbours of higher degree move one bin down.
    for (uint32_t u : graph.adjacency[v]) {
      if (cs.degree[u] <= d) continue;
      const int du = cs.degree[u], pu = pos[u], pw = bin[du];
      const uint32_t w = vert[pw];
      if (u != w) {
        pos[u] = pw; vert[pu] = w;
        pos[w] = pu; vert[pw] = u;
      }
      ++bin[du];
      --cs.degree[u];
    }
  }
  if (clique.size() < min_size) return {};
  return clique;
}

// ---- Partitions ----

MatchPartition partition_matches(const std::vector<Match>& matches, double cell_size) {
  MatchPartition p;
  if (matches.empty()) {
    p.width = p.height = 1;
    p.cells.resize(1);
    return p;
  }
  Eigen::Vector2f lo = Eigen::Vector2f::Constant(std::numeric_limits<float>::max()), hi = -lo;
  for (const auto& m : matches) {
    lo = lo.cwiseMin(m.target_centroid.head<2>());
    hi = hi.cwiseMax(m.target_centroid.head<2>());
  }
  p.width = std::max(1, static_cast<int>(std::ceil((hi.x() - lo.x()) / cell_size)));
  p.height = std::max(1, static_cast<int>(std::ceil((hi.y() - lo.y()) / cell_size)));
  p.cells.resize(static_cast<size_t>(p.width) * p.height);
  for (size_t i = 0; i < matches.size(); ++i) {
    const Eigen::Vector2f rel = (matches[i].target_centroid.head<2>() - lo) / static_cast<float>(cell_size);
    const int col = std::min(p.width - 1, static_cast<int>(rel.x()));
    const int row = std::min(p.height - 1, static_cast<int>(rel.y()));
    p.cells[static_cast<size_t>(row) * p.width + col].push_back(i);
  }
  return p;
}

namespace {

// The clique's rigid fit; members it leaves farther than the resolution from
// their target are dropped (pairwise consistency does not imply one rigid
// motion), and the fit is redone on the rest.
Recognition clique_recognition(const std::vector<Match>& matches, const ConsistencyGraph& g, int min_size,
                               double resolution) {
  Recognition r;
  for (uint32_t i : find_maximum_clique(g, static_cast<size_t>(min_size))) r.matches.push_back(matches[i]);
  if (r.matches.empty()) return r;
  for (int round = 0; round < 2; ++round) {
    r.transform = estimate_transform(r.matches);
    std::vector<Match> inliers;
    for (const auto& m : r.matches)
      if ((r.transform * m.source_centroid.cast<double>() - m.target_centroid.cast<double>()).norm() <= resolution)
        inliers.push_back(m);
    if (inliers.size() == r.matches.size()) break;
    r.matches = std::move(inliers);
    if (static_cast<int>(r.matches.size()) < min_size) return {};
  }
  r.transform = estimate_transform(r.matches);
  return r;
}

}  // namespace

std::vector<Recognition> recognize_greedy(const std::vector<Match>& matches, const RecognizerParams& p) {
  std::vector<Recognition> out;
  std::vector<bool> taken(matches.size(), false);
  const float res = static_cast<float>(p.resolution_m);
  for (size_t i = 0; i < matches.size(); ++i) {
    if (taken[i]) continue;
    std::vector<size_t> set{i};
    for (size_t j = 0; j < matches.size(); ++j) {
      if (j == i || taken[j]) continue;
      bool ok = true;
      for (size_t k : set) ok &= compatible(matches[j], matches[k], res);
      if (ok) set.push_back(j);
    }
    if (static_cast<int>(set.size()) < p.min_cluster_size) continue;
    for (size_t k : set) taken[k] = true;
    // A rigid fit of the set; members it cannot place within the resolution leave.
    Recognition r;
    for (size_t k : set) r.matches.push_back(matches[k]);
    const Eigen::Isometry3d T = estimate_transform(r.matches);
    std::vector<Match> inliers;
    for (const auto& m : r.matches)
      if ((T * m.source_centroid.cast<double>() - m.target_centroid.cast<double>()).norm() <= p.resolution_m)
        inliers.push_back(m);
    if (static_cast<int>(inliers.size()) < p.min_cluster_size) continue;
    r.matches = std::move(inliers);
    r.transform = estimate_transform(r.matches);
    out.push_back(std::move(r));
  }
  return out;
}

std::vector<Recognition> recognize_partitioned(const std::vector<Match>& matches, const RecognizerParams& p) {
  const MatchPartition part = partition_matches(matches, 2 * p.local_map_radius_m);
  ConsistencyGraph g(matches.size());
  const float res = static_cast<float>(p.resolution_m);
  auto test_cells = [&](const std::vector<size_t>& a, const std::vector<size_t>& b, bool same) {
    for (size_t x = 0; x < a.size(); ++x)
      for (size_t y = same ? x + 1 : 0; y < b.size(); ++y)
        if (compatible(matches[a[x]], matches[b[y]], res))
          g.add_edge(static_cast<uint32_t>(a[x]), static_cast<uint32_t>(b[y]));
  };
  for (int row = 0; row < part.height; ++row)
    for (int col = 0; col < part.width; ++col) {
      const auto& cell = part.at(row, col);
      test_cells(cell, cell, true);
      // Right, bottom-right, bottom and bottom-left: each neighbouring pair once.
      const int dr[4] = {0, 1, 1, 1}, dc[4] = {1, 1, 0, -1};
      for (int k = 0; k < 4; ++k) {
        const int r = row + dr[k], c = col + dc[k];
        if (r < 0 || c < 0 || r >= part.height || c >= part.width) continue;
        test_cells(cell, part.at(r, c), false);
      }
    }
  Recognition rec = clique_recognition(matches, g, p.min_cluster_size, p.resolution_m);
  if (rec.matches.empty()) return {};
  return {rec};
}

IncrementalRecognizer::IncrementalRecognizer(const RecognizerParams& p) : params_(p) {}

std::vector<Recognition> IncrementalRecognizer::recognize(const std::vector<Match>& matches) {
  const double d_max = 2 * params_.local_map_radius_m + params_.resolution_m;
  const double d_cache = params_.max_consistency_distance_for_caching_m + params_.resolution_m;
  const double invalidate = 0.5 * params_.max_consistency_distance_for_caching_m;
  const float res = static_cast<float>(params_.resolution_m);
  auto key = [](const Match& m) { return (static_cast<uint64_t>(m.source) << 32) ^ static_cast<uint64_t>(m.target); };
  // Consistency distance, or infinity when the targets are too far apart to matter.
  auto distance = [&](const Match& a, const Match& b) {
    if ((a.target_centroid - b.target_centroid).norm() > d_max) return INFINITY;
    return consistency_distance(a, b);
  };

  ConsistencyGraph g(matches.size());
  std::vector<int64_t> slot_of_match(matches.size(), -1);
  std::vector<int64_t> match_of_slot(slots_.size(), -1);
  std::vector<size_t> fresh;
  // 1. Which matches are still cached (same pair, centroids moved less than the invalidation distance).
  for (size_t i = 0; i < matches.size(); ++i) {
    auto it = slot_of_.find(key(matches[i]));
    if (it != slot_of_.end()) {
      Cached& c = slots_[it->second];
      const double moved = (c.match.source_centroid - matches[i].source_centroid).norm() +
                           (c.match.target_centroid - matches[i].target_centroid).norm();
      if (moved < invalidate) {
        slot_of_match[i] = it->second;
        match_of_slot[it->second] = static_cast<int64_t>(i);
        continue;
      }
    }
    fresh.push_back(i);
  }
  // Slots not claimed this call are released.
  for (uint32_t s = 0; s < slots_.size(); ++s)
    if (slots_[s].used && match_of_slot[s] < 0) {
      slots_[s].used = false;
      slots_[s].consistent.clear();
      free_.push_back(s);
    }
  // 2. Cached matches: re-test their cached neighbours that are still present.
  for (size_t i = 0; i < matches.size(); ++i) {
    if (slot_of_match[i] < 0) continue;
    Cached& c = slots_[static_cast<size_t>(slot_of_match[i])];
    c.match = matches[i];
    std::vector<uint32_t> keep;
    for (uint32_t other : c.consistent) {
      const int64_t j = other < match_of_slot.size() ? match_of_slot[other] : -1;
      if (j < 0) continue;
      const float d = distance(matches[i], matches[static_cast<size_t>(j)]);
      if (d > d_max) continue;
      keep.push_back(other);
      if (d <= res && static_cast<size_t>(j) > i && compatible(matches[i], matches[static_cast<size_t>(j)], res)) g.add_edge(static_cast<uint32_t>(i), static_cast<uint32_t>(j));
    }
    c.consistent = std::move(keep);
  }
  // 3. New matches, by partition of D_max cells: tested against everything cached nearby.
  std::vector<Match> fresh_matches;
  for (size_t i : fresh) fresh_matches.push_back(matches[i]);
  std::vector<size_t> cached_now;
  for (size_t i = 0; i < matches.size(); ++i)
    if (slot_of_match[i] >= 0) cached_now.push_back(i);
  // Cached matches (old) are tested against all new ones; the partition only orders the new ones,
  // and cells further than D_max apart cannot be consistent (distance() says so).
  const MatchPartition part = partition_matches(fresh_matches, d_max);
  for (int row = 0; row < part.height; ++row)
    for (int col = 0; col < part.width; ++col)
      for (size_t f : part.at(row, col)) {
        const size_t i = fresh[f];
        uint32_t s;
        if (!free_.empty()) {
          s = free_.back();
          free_.pop_back();
        } else {
          s = static_cast<uint32_t>(slots_.size());
          slots_.emplace_back();
          match_of_slot.push_back(-1);
        }
        Cached& c = slots_[s];
        c.match = matches[i];
        c.used = true;
        c.consistent.clear();
        for (size_t j : cached_now) {
          const float d = distance(matches[i], matches[j]);
          if (d > d_cache) continue;
          const uint32_t other = static_cast<uint32_t>(slot_of_match[j]);
          c.consistent.push_back(other);
          slots_[other].consistent.push_back(s);
          if (d <= res && compatible(matches[i], matches[j], res))
            g.add_edge(static_cast<uint32_t>(std::min(i, j)), static_cast<uint32_t>(std::max(i, j)));
        }
        slot_of_match[i] = s;
        match_of_slot[s] = static_cast<int64_t>(i);
        cached_now.push_back(i);
      }
  // 4. The pair -> slot map of this call.
  slot_of_.clear();
  for (size_t i = 0; i < matches.size(); ++i) slot_of_[key(matches[i])] = static_cast<uint32_t>(slot_of_match[i]);
  Recognition rec = clique_recognition(matches, g, params_.min_cluster_size, params_.resolution_m);
  if (rec.matches.empty()) return {};
  return {rec};
}

std::vector<Recognition> Recognizer::recognize(const std::vector<Match>& matches) {
  switch (params_.kind) {
    case RecognizerParams::Kind::kGreedy: return recognize_greedy(matches, params_);
    case RecognizerParams::Kind::kPartitioned: return recognize_partitioned(matches, params_);
    default: return incremental_.recognize(matches);
  }
}

}  // namespace segmap
