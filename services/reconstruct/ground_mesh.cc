#include "services/reconstruct/ground_mesh.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <unordered_map>

#include <opencv2/imgproc.hpp>

#include "absl/strings/str_cat.h"

namespace semedge::reconstruct {
namespace {

// The horizontal unit vector to the vehicle's left.
Eigen::Vector2d LeftOf(const GroundSample& sample) {
  const Eigen::Vector3d left = sample.up_in_tile.cross(sample.forward_in_tile);
  Eigen::Vector2d xy = left.head<2>();
  if (xy.norm() < 1e-9) return Eigen::Vector2d::UnitY();
  return xy.normalized();
}

Eigen::Vector2d ForwardOf(const GroundSample& sample) {
  Eigen::Vector2d xy = sample.forward_in_tile.head<2>();
  if (xy.norm() < 1e-9) return Eigen::Vector2d::UnitX();
  return xy.normalized();
}

// dz per metre to the left on the plane normal to the vehicle's up axis.
double RollSlope(const GroundSample& sample, const Eigen::Vector2d& left) {
  const Eigen::Vector3d& up = sample.up_in_tile;
  if (up.z() < 1e-3) return 0.0;
  return -(up.x() * left.x() + up.y() * left.y()) / up.z();
}

double SegmentDistance(const Eigen::Vector2d& q, const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
  const Eigen::Vector2d ab = b - a;
  const double length2 = ab.squaredNorm();
  const double t = length2 > 1e-12 ? std::clamp((q - a).dot(ab) / length2, 0.0, 1.0) : 0.0;
  return (q - a - t * ab).norm();
}

// A coarse grid of sample indices for neighbour queries.
class SampleGrid {
 public:
  SampleGrid(const std::vector<GroundSample>& samples, double cell_m) : cell_m_(cell_m) {
    for (size_t i = 0; i < samples.size(); ++i) {
      cells_[Key(samples[i].point_in_tile.head<2>())].push_back(static_cast<int>(i));
    }
  }
  template <typename F>
  void ForEachNear(const Eigen::Vector2d& xy, double radius_m, F&& f) const {
    const int64_t x0 = static_cast<int64_t>(std::floor((xy.x() - radius_m) / cell_m_));
    const int64_t x1 = static_cast<int64_t>(std::floor((xy.x() + radius_m) / cell_m_));
    const int64_t y0 = static_cast<int64_t>(std::floor((xy.y() - radius_m) / cell_m_));
    const int64_t y1 = static_cast<int64_t>(std::floor((xy.y() + radius_m) / cell_m_));
    for (int64_t ix = x0; ix <= x1; ++ix) {
      for (int64_t iy = y0; iy <= y1; ++iy) {
        const auto it = cells_.find(Pack(ix, iy));
        if (it == cells_.end()) continue;
        for (int i : it->second) f(i);
      }
    }
  }

 private:
  static int64_t Pack(int64_t ix, int64_t iy) { return (ix << 32) ^ (iy & 0xffffffff); }
  int64_t Key(const Eigen::Vector2d& xy) const {
    return Pack(static_cast<int64_t>(std::floor(xy.x() / cell_m_)),
                static_cast<int64_t>(std::floor(xy.y() / cell_m_)));
  }
  double cell_m_;
  std::unordered_map<int64_t, std::vector<int>> cells_;
};

}  // namespace

GroundSample GroundSampleFromPose(const geo::Rigid3d& tile_from_vehicle,
                                  const geo::Rigid3d& camera_from_vehicle,
                                  double camera_height_m,
                                  int trace) {
  GroundSample sample;
  const Eigen::Vector3d camera_in_vehicle = camera_from_vehicle.Inverse().translation;
  sample.up_in_tile = tile_from_vehicle.rotation * Eigen::Vector3d::UnitZ();
  sample.forward_in_tile = tile_from_vehicle.rotation * Eigen::Vector3d::UnitX();
  sample.point_in_tile = tile_from_vehicle * camera_in_vehicle - camera_height_m * sample.up_in_tile;
  sample.trace = trace;
  return sample;
}

absl::Status GroundMesh::Options::Validate() const {
  if (!(extend_m >= 0.0)) return absl::InvalidArgumentError("extend_m: must be >= 0");
  if (!(extend_step_m > 0.05)) return absl::InvalidArgumentError("extend_step_m: must be > 0.05");
  if (!(station_half_length_m > 0.0))
    return absl::InvalidArgumentError("station_half_length_m: must be > 0");
  if (!(lateral_window_m > 0.0)) return absl::InvalidArgumentError("lateral_window_m: must be > 0");
  if (!(roll_prior_m2 > 0.0)) return absl::InvalidArgumentError("roll_prior_m2: must be > 0");
  if (!(max_edge_m > 0.0)) return absl::InvalidArgumentError("max_edge_m: must be > 0");
  if (!(index_cell_m > 0.1)) return absl::InvalidArgumentError("index_cell_m: must be > 0.1");
  return absl::OkStatus();
}

absl::StatusOr<GroundMesh> GroundMesh::Build(const std::vector<GroundSample>& samples,
                                             const Options& options) {
  if (absl::Status valid = options.Validate(); !valid.ok()) return valid;
  if (samples.size() < 2) {
    return absl::InvalidArgumentError(
        absl::StrCat("samples: need at least 2 ground samples, got ", samples.size()));
  }
  for (size_t i = 0; i < samples.size(); ++i) {
    if (!samples[i].point_in_tile.allFinite() || !samples[i].up_in_tile.allFinite() ||
        !samples[i].forward_in_tile.allFinite()) {
      return absl::InvalidArgumentError(absl::StrCat("samples[", i, "]: not finite"));
    }
  }
  GroundMesh mesh;
  mesh.options_ = options;
  const SampleGrid grid(samples, 10.0);
  const double query_radius_m =
      std::hypot(options.station_half_length_m, std::max(options.lateral_window_m, options.extend_m));

  // Neighbours along each trace: a trace's samples in their order, linked where not too far
  // apart (the traces' samples may come interleaved).
  std::vector<int> previous(samples.size(), -1);
  std::vector<int> next(samples.size(), -1);
  std::unordered_map<int, int> last_of_trace;
  for (size_t i = 0; i < samples.size(); ++i) {
    const auto [it, first] = last_of_trace.try_emplace(samples[i].trace, static_cast<int>(i));
    if (first) continue;
    const int j = it->second;
    it->second = static_cast<int>(i);
    const double gap_m = (samples[i].point_in_tile - samples[j].point_in_tile).head<2>().norm();
    if (gap_m > 4.0 * options.station_half_length_m) continue;
    next[j] = static_cast<int>(i);
    previous[i] = j;
  }

  // Crossfall per sample, then the sample and its sideways extension as mesh vertices.
  for (size_t i = 0; i < samples.size(); ++i) {
    const GroundSample& sample = samples[i];
    const Eigen::Vector2d xy = sample.point_in_tile.head<2>();
    const Eigen::Vector2d left = LeftOf(sample);
    const Eigen::Vector2d forward = ForwardOf(sample);
    // Normal equations of z = a + b * t with the mean roll slope of the same lane as prior.
    double prior_sum = 0.0;
    int prior_count = 0;
    double s1 = 0.0, st = 0.0, stt = 0.0, sz = 0.0, stz = 0.0;
    grid.ForEachNear(xy, query_radius_m, [&](int j) {
      const GroundSample& other = samples[j];
      const Eigen::Vector2d d = other.point_in_tile.head<2>() - xy;
      const double along = d.dot(forward);
      const double t = d.dot(left);
      if (std::abs(along) > options.station_half_length_m || std::abs(t) > options.lateral_window_m)
        return;
      // Only samples heading roughly along this road give a slope across it.
      if (std::abs(ForwardOf(other).dot(forward)) < 0.8) return;
      const double z = other.point_in_tile.z() - sample.point_in_tile.z();
      s1 += 1.0;
      st += t;
      stt += t * t;
      sz += z;
      stz += t * z;
      if (std::abs(t) < 1.0) {
        // The other's roll, expressed along this sample's left axis.
        const Eigen::Vector2d other_left = LeftOf(other);
        prior_sum += RollSlope(other, other_left) * (other_left.dot(left) >= 0 ? 1.0 : -1.0);
        ++prior_count;
      }
    });
    const double prior = prior_count > 0 ? prior_sum / prior_count : RollSlope(sample, left);
    Eigen::Matrix2d normal;
    normal << s1, st, st, stt + options.roll_prior_m2;
    const Eigen::Vector2d rhs(sz, stz + options.roll_prior_m2 * prior);
    double slope = prior;
    if (std::abs(normal.determinant()) > 1e-12) slope = normal.ldlt().solve(rhs)(1);

    // Height offset at lateral offset t: the fitted slope, mirrored beyond a known crown
    // that the slope rises towards.
    const double crown = sample.crown_left_m.value_or(0.0);
    const bool crowned = sample.crown_left_m.has_value() && slope * crown > 0.0;
    auto rise = [&](double t) {
      if (crowned && t * crown > 0.0 && std::abs(t) > std::abs(crown)) return slope * (2.0 * crown - t);
      return slope * t;
    };
    mesh.vertices_.push_back(sample.point_in_tile);
    const int steps = static_cast<int>(std::floor(options.extend_m / options.extend_step_m + 1e-9));
    for (int side : {-1, 1}) {
      for (int k = 1; k <= steps; ++k) {
        const double s = side * k * options.extend_step_m;
        const Eigen::Vector2d q = xy + s * left;
        // Extend only while this trace stays the nearest (Voronoi across traces).
        // The distance to another trace is taken to its polyline (the segments between
        // consecutive samples): in a bend, a sample a few metres along is rotated, and its
        // lateral offset alone would make the outer side look closer to it than it is.
        double other_m = std::numeric_limits<double>::infinity();
        grid.ForEachNear(q, options.extend_m + options.station_half_length_m, [&](int j) {
          if (samples[j].trace == sample.trace) return;
          const Eigen::Vector2d p = samples[j].point_in_tile.head<2>();
          other_m = std::min(other_m, (q - p).norm());
          for (int k : {previous[j], next[j]}) {
            if (k < 0) continue;
            other_m = std::min(other_m, SegmentDistance(q, p, samples[k].point_in_tile.head<2>()));
          }
        });
        if (other_m < std::abs(s)) {
          // A last point halfway to the other trace, where the two sides meet (the crown).
          const double meet = 0.5 * (std::abs(s) + other_m);
          if (meet > std::abs(s) - options.extend_step_m + 0.1) {
            const double t = side * meet;
            const Eigen::Vector2d m = xy + t * left;
            mesh.vertices_.emplace_back(m.x(), m.y(), sample.point_in_tile.z() + rise(t));
          }
          break;
        }
        if (crowned && s * crown > 0.0 && std::abs(s) > std::abs(crown) + 0.1 &&
            std::abs(s) - options.extend_step_m + 0.1 < std::abs(crown)) {
          // A vertex on the crown keeps the ridge sharp.
          const Eigen::Vector2d c = xy + crown * left;
          mesh.vertices_.emplace_back(c.x(), c.y(), sample.point_in_tile.z() + rise(crown));
        }
        mesh.vertices_.emplace_back(q.x(), q.y(), sample.point_in_tile.z() + rise(s));
      }
    }
  }

  // Delaunay in the horizontal plane, about the centroid (Subdiv2D works in float).
  Eigen::Vector2d lo = mesh.vertices_[0].head<2>();
  Eigen::Vector2d hi = lo;
  Eigen::Vector2d centroid = Eigen::Vector2d::Zero();
  for (const Eigen::Vector3d& v : mesh.vertices_) {
    lo = lo.cwiseMin(v.head<2>());
    hi = hi.cwiseMax(v.head<2>());
    centroid += v.head<2>();
  }
  centroid /= static_cast<double>(mesh.vertices_.size());
  const cv::Rect2f rect(static_cast<float>(lo.x() - centroid.x() - 10.0),
                        static_cast<float>(lo.y() - centroid.y() - 10.0),
                        static_cast<float>(hi.x() - lo.x() + 20.0),
                        static_cast<float>(hi.y() - lo.y() + 20.0));
  cv::Subdiv2D subdiv(rect);
  std::unordered_map<int, int> vertex_of_id;
  for (size_t i = 0; i < mesh.vertices_.size(); ++i) {
    const Eigen::Vector2d p = mesh.vertices_[i].head<2>() - centroid;
    const int id = subdiv.insert(cv::Point2f(static_cast<float>(p.x()), static_cast<float>(p.y())));
    vertex_of_id.emplace(id, static_cast<int>(i));
  }
  std::vector<cv::Vec6f> triangles;
  subdiv.getTriangleList(triangles);
  for (const cv::Vec6f& t : triangles) {
    Triangle triangle;
    bool ok = true;
    for (int k = 0; k < 3 && ok; ++k) {
      const int id = subdiv.findNearest(cv::Point2f(t[2 * k], t[2 * k + 1]));
      const auto it = vertex_of_id.find(id);
      if (it == vertex_of_id.end()) {
        ok = false;
      } else {
        triangle.v[k] = it->second;
      }
    }
    if (!ok) continue;
    const Eigen::Vector3d& a = mesh.vertices_[triangle.v[0]];
    const Eigen::Vector3d& b = mesh.vertices_[triangle.v[1]];
    const Eigen::Vector3d& c = mesh.vertices_[triangle.v[2]];
    const double max_edge = std::max({(a - b).head<2>().norm(), (b - c).head<2>().norm(),
                                      (c - a).head<2>().norm()});
    if (max_edge > options.max_edge_m) continue;
    Eigen::Matrix3d m;
    m << 1, a.x(), a.y(), 1, b.x(), b.y(), 1, c.x(), c.y();
    if (std::abs(m.determinant()) < 1e-6) continue;
    triangle.plane = m.partialPivLu().solve(Eigen::Vector3d(a.z(), b.z(), c.z()));
    // Counterclockwise seen from above.
    const double cross = (b - a).head<2>().x() * (c - a).head<2>().y() -
                         (b - a).head<2>().y() * (c - a).head<2>().x();
    if (cross < 0) std::swap(triangle.v[1], triangle.v[2]);
    mesh.triangles_.push_back(triangle);
  }
  if (mesh.triangles_.empty()) {
    return absl::FailedPreconditionError("ground mesh: no triangle left (samples collinear?)");
  }
  for (size_t i = 0; i < mesh.triangles_.size(); ++i) {
    Eigen::Vector2d tlo = mesh.vertices_[mesh.triangles_[i].v[0]].head<2>();
    Eigen::Vector2d thi = tlo;
    for (int k = 1; k < 3; ++k) {
      tlo = tlo.cwiseMin(mesh.vertices_[mesh.triangles_[i].v[k]].head<2>());
      thi = thi.cwiseMax(mesh.vertices_[mesh.triangles_[i].v[k]].head<2>());
    }
    const double cell = options.index_cell_m;
    for (int64_t ix = static_cast<int64_t>(std::floor(tlo.x() / cell));
         ix <= static_cast<int64_t>(std::floor(thi.x() / cell));
         ++ix) {
      for (int64_t iy = static_cast<int64_t>(std::floor(tlo.y() / cell));
           iy <= static_cast<int64_t>(std::floor(thi.y() / cell));
           ++iy) {
        mesh.cells_[mesh.CellKey(ix, iy)].push_back(static_cast<int>(i));
      }
    }
  }
  return mesh;
}

bool GroundMesh::Contains(int t, const Eigen::Vector2d& xy) const {
  const Triangle& triangle = triangles_[t];
  for (int k = 0; k < 3; ++k) {
    const Eigen::Vector2d a = vertices_[triangle.v[k]].head<2>();
    const Eigen::Vector2d b = vertices_[triangle.v[(k + 1) % 3]].head<2>();
    const Eigen::Vector2d ab = b - a;
    const Eigen::Vector2d ap = xy - a;
    if (ab.x() * ap.y() - ab.y() * ap.x() < -1e-9 * ab.norm()) return false;
  }
  return true;
}

int GroundMesh::Locate(const Eigen::Vector2d& xy) const {
  const int64_t ix = static_cast<int64_t>(std::floor(xy.x() / options_.index_cell_m));
  const int64_t iy = static_cast<int64_t>(std::floor(xy.y() / options_.index_cell_m));
  const auto it = cells_.find(CellKey(ix, iy));
  if (it == cells_.end()) return -1;
  for (int t : it->second) {
    if (Contains(t, xy)) return t;
  }
  return -1;
}

std::optional<Eigen::Vector3d> GroundMesh::PlaneAt(const Eigen::Vector2d& xy_in_tile) const {
  const int t = Locate(xy_in_tile);
  if (t < 0) return std::nullopt;
  return triangles_[t].plane;
}

std::optional<double> GroundMesh::Height(const Eigen::Vector2d& xy_in_tile) const {
  const std::optional<Eigen::Vector3d> plane = PlaneAt(xy_in_tile);
  if (!plane) return std::nullopt;
  return (*plane)(0) + (*plane)(1) * xy_in_tile.x() + (*plane)(2) * xy_in_tile.y();
}

std::optional<Eigen::Vector3d> GroundMesh::Normal(const Eigen::Vector2d& xy_in_tile) const {
  const std::optional<Eigen::Vector3d> plane = PlaneAt(xy_in_tile);
  if (!plane) return std::nullopt;
  return Eigen::Vector3d(-(*plane)(1), -(*plane)(2), 1.0).normalized();
}

std::optional<GroundMesh::Hit> GroundMesh::IntersectRay(const Eigen::Vector3d& origin_in_tile,
                                                        const Eigen::Vector3d& direction_in_tile) const {
  const Eigen::Vector3d& o = origin_in_tile;
  const Eigen::Vector3d d = direction_in_tile.normalized();
  int current = Locate(o.head<2>());
  if (current < 0) return std::nullopt;
  double previous_s = std::numeric_limits<double>::quiet_NaN();
  for (int iteration = 0; iteration < 16; ++iteration) {
    const Eigen::Vector3d& c = triangles_[current].plane;
    const double denominator = d.z() - c(1) * d.x() - c(2) * d.y();
    if (denominator > -1e-9) return std::nullopt;  // parallel to or rising above the plane
    const double s = (c(0) + c(1) * o.x() + c(2) * o.y() - o.z()) / denominator;
    if (s <= 0.0) return std::nullopt;
    const Eigen::Vector3d p = o + s * d;
    // Near convergence the point stays in the current triangle: no index lookup then.
    const int next = Contains(current, p.head<2>()) ? current : Locate(p.head<2>());
    if (next < 0) return std::nullopt;
    if (next == current || std::abs(s - previous_s) < 1e-7) {
      Hit hit;
      hit.point_in_tile = p;
      hit.normal_in_tile = Eigen::Vector3d(-c(1), -c(2), 1.0).normalized();
      hit.distance_m = s;
      return hit;
    }
    previous_s = s;
    current = next;
  }
  return std::nullopt;
}

}  // namespace semedge::reconstruct
