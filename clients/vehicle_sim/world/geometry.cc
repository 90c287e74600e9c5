#include "clients/vehicle_sim/world/geometry.h"

#include <algorithm>
#include <cmath>
#include <numeric>

namespace semedge::vehicle_sim {
namespace {

double Cross(const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
  return a.x() * b.y() - a.y() * b.x();
}

Eigen::Vector2d LeftNormal(const Eigen::Vector2d& d) { return {-d.y(), d.x()}; }

}  // namespace

double PolylineLength(const Polyline2& polyline) {
  double length_m = 0.0;
  for (size_t i = 1; i < polyline.size(); ++i) length_m += (polyline[i] - polyline[i - 1]).norm();
  return length_m;
}

double PolylineLength(const Polyline3& polyline) {
  double length_m = 0.0;
  for (size_t i = 1; i < polyline.size(); ++i) length_m += (polyline[i] - polyline[i - 1]).norm();
  return length_m;
}

Polyline2 DensifyPolyline(const Polyline2& polyline, double max_spacing_m) {
  if (polyline.size() < 2) return polyline;
  Polyline2 out;
  out.push_back(polyline.front());
  for (size_t i = 1; i < polyline.size(); ++i) {
    const Eigen::Vector2d& a = polyline[i - 1];
    const Eigen::Vector2d& b = polyline[i];
    const int steps = std::max(1, static_cast<int>(std::ceil((b - a).norm() / max_spacing_m)));
    for (int k = 1; k < steps; ++k) out.push_back(a + (b - a) * (static_cast<double>(k) / steps));
    out.push_back(b);
  }
  return out;
}

Polyline2 RemoveNearDuplicates(const Polyline2& polyline, double min_spacing_m) {
  if (polyline.size() < 2) return polyline;
  Polyline2 out{polyline.front()};
  for (size_t i = 1; i + 1 < polyline.size(); ++i) {
    if ((polyline[i] - out.back()).norm() >= min_spacing_m &&
        (polyline[i] - polyline.back()).norm() >= min_spacing_m) {
      out.push_back(polyline[i]);
    }
  }
  out.push_back(polyline.back());
  return out;
}

Polyline2 RoundCorners(const Polyline2& polyline, double radius_m, double max_step_rad) {
  if (polyline.size() < 3) return polyline;
  Polyline2 out{polyline.front()};
  for (size_t i = 1; i + 1 < polyline.size(); ++i) {
    const Eigen::Vector2d& p = polyline[i];
    const Eigen::Vector2d in = p - polyline[i - 1];
    const Eigen::Vector2d out_dir = polyline[i + 1] - p;
    const double len_in = in.norm();
    const double len_out = out_dir.norm();
    if (len_in < 1e-9 || len_out < 1e-9) continue;
    const Eigen::Vector2d a = in / len_in;
    const Eigen::Vector2d b = out_dir / len_out;
    const double turn_rad = std::atan2(Cross(a, b), a.dot(b));
    const double abs_turn = std::abs(turn_rad);
    if (abs_turn < 1e-3) {
      out.push_back(p);
      continue;
    }
    // Each corner may use at most half of each adjacent segment.
    double tangent_m = radius_m * std::tan(0.5 * abs_turn);
    tangent_m = std::min({tangent_m, 0.5 * len_in, 0.5 * len_out});
    const double radius_eff_m = tangent_m / std::tan(0.5 * abs_turn);
    const Eigen::Vector2d start = p - a * tangent_m;
    const double side = turn_rad > 0 ? 1.0 : -1.0;
    const Eigen::Vector2d center = start + side * LeftNormal(a) * radius_eff_m;
    const int steps = std::max(1, static_cast<int>(std::ceil(abs_turn / max_step_rad)));
    const Eigen::Vector2d r0 = start - center;
    for (int k = 0; k <= steps; ++k) {
      const double angle = turn_rad * k / steps;
      const double c = std::cos(angle), s = std::sin(angle);
      out.emplace_back(center + Eigen::Vector2d(c * r0.x() - s * r0.y(), s * r0.x() + c * r0.y()));
    }
  }
  out.push_back(polyline.back());
  return RemoveNearDuplicates(out, 1e-3);
}

double SignedArea(const Polyline2& ring) {
  double area = 0.0;
  for (size_t i = 0, n = ring.size(); i < n; ++i) area += Cross(ring[i], ring[(i + 1) % n]);
  return 0.5 * area;
}

bool PointInRing(const Eigen::Vector2d& point, const Polyline2& ring) {
  bool inside = false;
  for (size_t i = 0, j = ring.size() - 1; i < ring.size(); j = i++) {
    const Eigen::Vector2d& a = ring[i];
    const Eigen::Vector2d& b = ring[j];
    if ((a.y() > point.y()) != (b.y() > point.y())) {
      const double x = a.x() + (point.y() - a.y()) * (b.x() - a.x()) / (b.y() - a.y());
      if (point.x() < x) inside = !inside;
    }
  }
  return inside;
}

double DistanceToSegment(const Eigen::Vector2d& point,
                         const Eigen::Vector2d& a,
                         const Eigen::Vector2d& b,
                         double* u) {
  const Eigen::Vector2d ab = b - a;
  const double len2 = ab.squaredNorm();
  double t = len2 > 0 ? (point - a).dot(ab) / len2 : 0.0;
  t = std::clamp(t, 0.0, 1.0);
  if (u != nullptr) *u = t;
  return (a + t * ab - point).norm();
}

double DistanceToPolyline(const Eigen::Vector2d& point, const Polyline2& polyline, bool closed) {
  double best = std::numeric_limits<double>::infinity();
  const size_t n = polyline.size();
  if (n == 1) return (polyline[0] - point).norm();
  const size_t segments = closed ? n : n - 1;
  for (size_t i = 0; i < segments; ++i) {
    best = std::min(best, DistanceToSegment(point, polyline[i], polyline[(i + 1) % n]));
  }
  return best;
}

std::vector<std::array<int, 3>> TriangulateRing(const Polyline2& ring) {
  std::vector<std::array<int, 3>> triangles;
  const int n = static_cast<int>(ring.size());
  if (n < 3) return triangles;
  std::vector<int> idx(n);
  std::iota(idx.begin(), idx.end(), 0);
  if (SignedArea(ring) < 0) std::reverse(idx.begin(), idx.end());
  auto is_ear = [&](int prev, int cur, int next) {
    const Eigen::Vector2d& a = ring[idx[prev]];
    const Eigen::Vector2d& b = ring[idx[cur]];
    const Eigen::Vector2d& c = ring[idx[next]];
    if (Cross(b - a, c - b) <= 1e-12) return false;
    for (size_t k = 0; k < idx.size(); ++k) {
      const int v = static_cast<int>(k);
      if (v == prev || v == cur || v == next) continue;
      const Eigen::Vector2d& p = ring[idx[k]];
      if (Cross(b - a, p - a) >= 0 && Cross(c - b, p - b) >= 0 && Cross(a - c, p - c) >= 0) {
        return false;
      }
    }
    return true;
  };
  int guard = 0;
  while (idx.size() > 3 && guard < 4 * n * n) {
    ++guard;
    const int m = static_cast<int>(idx.size());
    bool clipped = false;
    for (int cur = 0; cur < m; ++cur) {
      const int prev = (cur + m - 1) % m;
      const int next = (cur + 1) % m;
      if (is_ear(prev, cur, next)) {
        triangles.push_back({idx[prev], idx[cur], idx[next]});
        idx.erase(idx.begin() + cur);
        clipped = true;
        break;
      }
    }
    if (!clipped) {
      // Degenerate (collinear or self-touching) remainder: drop a collinear
      // vertex, or as a last resort cut the first convex corner.
      int drop = -1;
      for (int cur = 0; cur < m && drop < 0; ++cur) {
        const Eigen::Vector2d& a = ring[idx[(cur + m - 1) % m]];
        const Eigen::Vector2d& b = ring[idx[cur]];
        const Eigen::Vector2d& c = ring[idx[(cur + 1) % m]];
        if (std::abs(Cross(b - a, c - b)) <= 1e-12) drop = cur;
      }
      if (drop < 0) {
        for (int cur = 0; cur < m && drop < 0; ++cur) {
          const Eigen::Vector2d& a = ring[idx[(cur + m - 1) % m]];
          const Eigen::Vector2d& b = ring[idx[cur]];
          const Eigen::Vector2d& c = ring[idx[(cur + 1) % m]];
          if (Cross(b - a, c - b) > 0) {
            triangles.push_back({idx[(cur + m - 1) % m], idx[cur], idx[(cur + 1) % m]});
            drop = cur;
          }
        }
      }
      if (drop < 0) break;
      idx.erase(idx.begin() + drop);
    }
  }
  if (idx.size() == 3) {
    const Eigen::Vector2d& a = ring[idx[0]];
    const Eigen::Vector2d& b = ring[idx[1]];
    const Eigen::Vector2d& c = ring[idx[2]];
    if (Cross(b - a, c - b) > 1e-12) triangles.push_back({idx[0], idx[1], idx[2]});
  }
  return triangles;
}

Polyline2 ConvexHull(Polyline2 points) {
  std::sort(points.begin(), points.end(), [](const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
    return a.x() < b.x() || (a.x() == b.x() && a.y() < b.y());
  });
  if (points.size() < 3) return points;
  Polyline2 hull(2 * points.size());
  size_t k = 0;
  for (size_t i = 0; i < points.size(); ++i) {
    while (k >= 2 && Cross(hull[k - 1] - hull[k - 2], points[i] - hull[k - 2]) <= 0) --k;
    hull[k++] = points[i];
  }
  for (size_t i = points.size() - 1, t = k + 1; i > 0; --i) {
    while (k >= t && Cross(hull[k - 1] - hull[k - 2], points[i - 1] - hull[k - 2]) <= 0) --k;
    hull[k++] = points[i - 1];
  }
  hull.resize(k - 1);
  return hull;
}

ReferenceLine::ReferenceLine(Polyline2 points) : points_(RemoveNearDuplicates(points, 1e-6)) {
  const size_t n = points_.size();
  stations_m_.resize(n, 0.0);
  for (size_t i = 1; i < n; ++i) {
    stations_m_[i] = stations_m_[i - 1] + (points_[i] - points_[i - 1]).norm();
  }
  miters_.resize(n, Eigen::Vector2d::Zero());
  for (size_t i = 0; i < n && n >= 2; ++i) {
    const Eigen::Vector2d d_in = (points_[i > 0 ? i : 1] - points_[i > 0 ? i - 1 : 0]).normalized();
    const Eigen::Vector2d d_out =
        (points_[i + 1 < n ? i + 1 : n - 1] - points_[i + 1 < n ? i : n - 2]).normalized();
    const Eigen::Vector2d n_in = LeftNormal(d_in);
    const Eigen::Vector2d n_out = LeftNormal(d_out);
    Eigen::Vector2d m = n_in + n_out;
    const double m_norm = m.norm();
    if (m_norm < 1e-9) {
      miters_[i] = n_in;
      continue;
    }
    m /= m_norm;
    // Mitre scale 1 / cos(half turn), limited for very sharp turns.
    const double cos_half = std::max(m.dot(n_in), 0.5);
    miters_[i] = m / cos_half;
  }
}

int ReferenceLine::SegmentAt(double s_m) const {
  const int segments = num_segments();
  const auto it = std::upper_bound(stations_m_.begin(), stations_m_.end(), s_m);
  int i = static_cast<int>(it - stations_m_.begin()) - 1;
  return std::clamp(i, 0, segments - 1);
}

Eigen::Vector2d ReferenceLine::TangentAt(double s_m) const {
  const int i = SegmentAt(s_m);
  return (points_[i + 1] - points_[i]).normalized();
}

Eigen::Vector2d ReferenceLine::FramePoint(double s_m, double t_m) const {
  const int i = SegmentAt(s_m);
  const double len = stations_m_[i + 1] - stations_m_[i];
  const double u = len > 0 ? std::clamp((s_m - stations_m_[i]) / len, 0.0, 1.0) : 0.0;
  const Eigen::Vector2d a = points_[i] + t_m * miters_[i];
  const Eigen::Vector2d b = points_[i + 1] + t_m * miters_[i + 1];
  return a + u * (b - a);
}

Polyline2 ReferenceLine::OffsetCurve(double s0_m,
                                     double s1_m,
                                     double t_m,
                                     double max_spacing_m) const {
  const bool backwards = s1_m < s0_m;
  const double lo = std::min(s0_m, s1_m);
  const double hi = std::max(s0_m, s1_m);
  std::vector<double> stations{lo};
  for (double s : stations_m_) {
    if (s > lo + 1e-6 && s < hi - 1e-6) stations.push_back(s);
  }
  stations.push_back(hi);
  Polyline2 curve;
  curve.push_back(FramePoint(stations[0], t_m));
  for (size_t k = 1; k < stations.size(); ++k) {
    const double a = stations[k - 1];
    const double b = stations[k];
    const int steps = std::max(1, static_cast<int>(std::ceil((b - a) / max_spacing_m)));
    for (int j = 1; j <= steps; ++j) curve.push_back(FramePoint(a + (b - a) * j / steps, t_m));
  }
  if (backwards) std::reverse(curve.begin(), curve.end());
  return curve;
}

ReferenceLine::Projection ReferenceLine::ProjectOnSegment(int segment,
                                                          const Eigen::Vector2d& point) const {
  const Eigen::Vector2d& a = points_[segment];
  const Eigen::Vector2d& b = points_[segment + 1];
  double u = 0.0;
  Projection proj;
  proj.distance_m = DistanceToSegment(point, a, b, &u);
  proj.point = a + u * (b - a);
  proj.s_m = stations_m_[segment] + u * (stations_m_[segment + 1] - stations_m_[segment]);
  const double side = Cross(b - a, point - a);
  proj.t_m = side >= 0 ? proj.distance_m : -proj.distance_m;
  return proj;
}

ReferenceLine::Projection ReferenceLine::Project(const Eigen::Vector2d& point) const {
  Projection best;
  best.distance_m = std::numeric_limits<double>::infinity();
  for (int i = 0; i < num_segments(); ++i) {
    Projection proj = ProjectOnSegment(i, point);
    if (proj.distance_m < best.distance_m) best = proj;
  }
  return best;
}

}  // namespace semedge::vehicle_sim
