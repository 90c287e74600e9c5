#include "common/geo/douglas_peucker.h"

#include <algorithm>
#include <cstddef>
#include <utility>

namespace semedge::geo {
namespace {

// Marks the points of points[first..last] that Douglas-Peucker keeps (the ends are
// marked by the caller). Iterative, so long contours cannot overflow the stack.
void MarkKept(const std::vector<Eigen::Vector2d>& points,
              size_t first,
              size_t last,
              double epsilon,
              std::vector<bool>* kept) {
  std::vector<std::pair<size_t, size_t>> stack = {{first, last}};
  while (!stack.empty()) {
    const auto [begin, end] = stack.back();
    stack.pop_back();
    if (end <= begin + 1) continue;
    double worst_distance = -1.0;
    size_t worst = begin;
    for (size_t i = begin + 1; i < end; ++i) {
      const double distance = PointToSegmentDistance(points[i], points[begin], points[end]);
      if (distance > worst_distance) {
        worst_distance = distance;
        worst = i;
      }
    }
    if (worst_distance <= epsilon) continue;
    (*kept)[worst] = true;
    stack.emplace_back(begin, worst);
    stack.emplace_back(worst, end);
  }
}

}  // namespace

double PointToSegmentDistance(const Eigen::Vector2d& point, const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
  const Eigen::Vector2d ab = b - a;
  const double length_squared = ab.squaredNorm();
  if (length_squared <= 0.0) return (point - a).norm();
  const double u = std::clamp((point - a).dot(ab) / length_squared, 0.0, 1.0);
  return (point - (a + u * ab)).norm();
}

std::vector<Eigen::Vector2d> SimplifyPolyline(const std::vector<Eigen::Vector2d>& points, double epsilon) {
  if (points.size() <= 2) return points;
  std::vector<bool> kept(points.size(), false);
  kept.front() = true;
  kept.back() = true;
  MarkKept(points, 0, points.size() - 1, epsilon, &kept);
  std::vector<Eigen::Vector2d> simple;
  for (size_t i = 0; i < points.size(); ++i) {
    if (kept[i]) simple.push_back(points[i]);
  }
  return simple;
}

std::vector<Eigen::Vector2d> SimplifyRing(const std::vector<Eigen::Vector2d>& ring, double epsilon) {
  const size_t n = ring.size();
  if (n <= 3) return ring;
  Eigen::Vector2d centroid = Eigen::Vector2d::Zero();
  for (const Eigen::Vector2d& p : ring) centroid += p;
  centroid /= static_cast<double>(n);
  auto farthest_from = [&](const Eigen::Vector2d& origin) {
    size_t best = 0;
    double best_distance = -1.0;
    for (size_t i = 0; i < n; ++i) {
      const double distance = (ring[i] - origin).squaredNorm();
      if (distance > best_distance) {
        best_distance = distance;
        best = i;
      }
    }
    return best;
  };
  const size_t a = farthest_from(centroid);
  // Rotate so that the first split point comes first; then the ring is the open
  // polyline rotated[0..n-1] closed by one more copy of rotated[0].
  std::vector<Eigen::Vector2d> rotated(n + 1);
  for (size_t i = 0; i < n; ++i) rotated[i] = ring[(a + i) % n];
  rotated[n] = rotated[0];
  size_t b = 1;
  double b_distance = -1.0;
  for (size_t i = 1; i < n; ++i) {
    const double distance = (rotated[i] - rotated[0]).squaredNorm();
    if (distance > b_distance) {
      b_distance = distance;
      b = i;
    }
  }
  std::vector<bool> kept(n + 1, false);
  kept[0] = true;
  kept[b] = true;
  kept[n] = true;
  MarkKept(rotated, 0, b, epsilon, &kept);
  MarkKept(rotated, b, n, epsilon, &kept);
  std::vector<size_t> kept_indices;
  for (size_t i = 0; i < n; ++i) {
    if (kept[i]) kept_indices.push_back(i);
  }
  if (kept_indices.size() < 3) {
    // A sliver within epsilon of one chord: a ring needs a third point, the one farthest
    // from that chord.
    size_t third = 1;
    double third_distance = -1.0;
    for (size_t i = 1; i < n; ++i) {
      if (i == b) continue;
      const double distance = PointToSegmentDistance(rotated[i], rotated[0], rotated[b]);
      if (distance > third_distance) {
        third_distance = distance;
        third = i;
      }
    }
    kept_indices.insert(std::upper_bound(kept_indices.begin(), kept_indices.end(), third), third);
    return {rotated[kept_indices[0]], rotated[kept_indices[1]], rotated[kept_indices[2]]};
  }
  // The split points were kept unconditionally; drop each whose removal keeps every
  // original point between its neighbours within epsilon of their chord.
  for (const size_t split : {b, size_t{0}}) {
    const size_t m = kept_indices.size();
    if (m <= 3) break;
    const size_t position =
        std::find(kept_indices.begin(), kept_indices.end(), split) - kept_indices.begin();
    const size_t previous = kept_indices[(position + m - 1) % m];
    const size_t next = kept_indices[(position + 1) % m];
    bool redundant = true;
    for (size_t i = (previous + 1) % n; i != next && redundant; i = (i + 1) % n) {
      redundant = PointToSegmentDistance(rotated[i], rotated[previous], rotated[next]) <= epsilon;
    }
    if (redundant) kept_indices.erase(kept_indices.begin() + static_cast<std::ptrdiff_t>(position));
  }
  std::vector<Eigen::Vector2d> simple;
  simple.reserve(kept_indices.size());
  for (size_t i : kept_indices) simple.push_back(rotated[i]);
  return simple;
}

}  // namespace semedge::geo
