#include "clients/vehicle_sim/frontend/ground_motion.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <optional>
#include <unordered_map>
#include <utility>

#include <Eigen/Cholesky>
#include <Eigen/LU>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace semedge::vehicle_sim {
namespace {

struct Segment {
  Eigen::Vector2d begin;
  Eigen::Vector2d end;
  submap::SemanticClass semantic_class;
};

// The segments of a's ground polylines, bucketed on a square grid: a segment is in every cell
// its bounding box touches, so that one within a cell's size of a point is in the 3 x 3 cells
// around it.
class SegmentGrid {
 public:
  SegmentGrid(const std::vector<GroundPolyline>& polylines, double cell_m) : cell_m_(cell_m) {
    for (const GroundPolyline& polyline : polylines) {
      const size_t n = polyline.points_in_vehicle_m.size();
      const size_t edges = polyline.closed ? n : (n > 0 ? n - 1 : 0);
      for (size_t i = 0; i < edges; ++i) {
        Add({polyline.points_in_vehicle_m[i], polyline.points_in_vehicle_m[(i + 1) % n], polyline.semantic_class});
      }
    }
  }

  // The nearest point within max_distance_m on a segment of the class that runs within
  // about 37 degrees of `direction` (either way), with the segment: the end of a dash only
  // matches the end of a dash, not its sides a few centimetres away.
  std::optional<std::pair<Eigen::Vector2d, const Segment*>> Nearest(const Eigen::Vector2d& point,
                                                                    const Eigen::Vector2d& direction,
                                                                    submap::SemanticClass semantic_class,
                                                                    double max_distance_m) const {
    const int64_t cx = Cell(point.x());
    const int64_t cy = Cell(point.y());
    double best_squared = max_distance_m * max_distance_m;
    std::optional<std::pair<Eigen::Vector2d, const Segment*>> best;
    for (int64_t dx = -1; dx <= 1; ++dx) {
      for (int64_t dy = -1; dy <= 1; ++dy) {
        const auto cell = cells_.find(Key(cx + dx, cy + dy));
        if (cell == cells_.end()) continue;
        for (const int index : cell->second) {
          const Segment& segment = segments_[index];
          if (segment.semantic_class != semantic_class) continue;
          const Eigen::Vector2d along = segment.end - segment.begin;
          if (std::abs(along.dot(direction)) < kMinDirectionCosine * along.norm()) continue;
          const std::optional<Eigen::Vector2d> closest = Foot(segment, point);
          if (!closest) continue;
          const double squared = (*closest - point).squaredNorm();
          if (squared < best_squared) {
            best_squared = squared;
            best = std::make_pair(*closest, &segment);
          }
        }
      }
    }
    return best;
  }

 private:
  // The foot of the perpendicular from the point, where it falls on the segment. Beyond its
  // ends nothing matches: an end may be where the range cut the outline, not the marking's.
  static std::optional<Eigen::Vector2d> Foot(const Segment& segment, const Eigen::Vector2d& point) {
    const Eigen::Vector2d d = segment.end - segment.begin;
    const double length_squared = d.squaredNorm();
    if (length_squared <= 0.0) return std::nullopt;
    const double s = (point - segment.begin).dot(d) / length_squared;
    if (s < 0.0 || s > 1.0) return std::nullopt;
    return segment.begin + s * d;
  }

  int64_t Cell(double coordinate_m) const { return static_cast<int64_t>(std::floor(coordinate_m / cell_m_)); }
  static uint64_t Key(int64_t x, int64_t y) {
    return (static_cast<uint64_t>(x) << 32) ^ (static_cast<uint64_t>(y) & 0xffffffffu);
  }

  void Add(const Segment& segment) {
    const int index = static_cast<int>(segments_.size());
    segments_.push_back(segment);
    const int64_t x0 = Cell(std::min(segment.begin.x(), segment.end.x()));
    const int64_t x1 = Cell(std::max(segment.begin.x(), segment.end.x()));
    const int64_t y0 = Cell(std::min(segment.begin.y(), segment.end.y()));
    const int64_t y1 = Cell(std::max(segment.begin.y(), segment.end.y()));
    for (int64_t x = x0; x <= x1; ++x) {
      for (int64_t y = y0; y <= y1; ++y) cells_[Key(x, y)].push_back(index);
    }
  }

  static constexpr double kMinDirectionCosine = 0.8;

  double cell_m_;
  std::vector<Segment> segments_;
  std::unordered_map<uint64_t, std::vector<int>> cells_;
};

// Clips the segment to begin.x, end.x in [min_x, max_x] (Liang-Barsky along x); false where
// nothing is left. An end inside the range is left exactly as it was.
bool ClipX(Eigen::Vector2d* begin, Eigen::Vector2d* end, double min_x, double max_x) {
  const double dx = end->x() - begin->x();
  double t0 = 0.0;
  double t1 = 1.0;
  if (std::abs(dx) < 1e-12) {
    return begin->x() >= min_x && begin->x() <= max_x;
  }
  double ta = (min_x - begin->x()) / dx;
  double tb = (max_x - begin->x()) / dx;
  if (ta > tb) std::swap(ta, tb);
  t0 = std::max(t0, ta);
  t1 = std::min(t1, tb);
  if (t0 >= t1) return false;
  const Eigen::Vector2d b = *begin + t0 * (*end - *begin);
  const Eigen::Vector2d e = *begin + t1 * (*end - *begin);
  if (t0 > 0.0) *begin = b;
  if (t1 < 1.0) *end = e;
  return true;
}

// Distance at which a yaw step counts as a translation step: the middle of the range, m.
constexpr double kLeverArmM = 10.0;

}  // namespace

Eigen::Vector2d PlanarMotion::operator*(const Eigen::Vector2d& point_in_b) const {
  const double c = std::cos(yaw_rad);
  const double s = std::sin(yaw_rad);
  return Eigen::Vector2d(c * point_in_b.x() - s * point_in_b.y(), s * point_in_b.x() + c * point_in_b.y()) +
         translation_m;
}

absl::Status GroundMotion::Options::Validate() const {
  if (!(min_range_m >= 0.0 && max_range_m > min_range_m)) {
    return absl::InvalidArgumentError("ground motion: need 0 <= min_range_m < max_range_m");
  }
  if (!(sample_spacing_m > 0.0)) return absl::InvalidArgumentError("ground motion: sample_spacing_m must be > 0");
  if (!(final_match_distance_m > 0.0 && initial_match_distance_m >= final_match_distance_m)) {
    return absl::InvalidArgumentError(
        "ground motion: need 0 < final_match_distance_m <= initial_match_distance_m");
  }
  if (max_iterations < 1) return absl::InvalidArgumentError("ground motion: max_iterations must be >= 1");
  if (min_inliers < 3) return absl::InvalidArgumentError("ground motion: min_inliers must be >= 3");
  if (!(max_forward_sigma_m > 0.0)) return absl::InvalidArgumentError("ground motion: max_forward_sigma_m must be > 0");
  if (!(min_pixel_sigma_px > 0.0)) return absl::InvalidArgumentError("ground motion: min_pixel_sigma_px must be > 0");
  return absl::OkStatus();
}

GroundMotion::GroundMotion(const submap::CameraCalibration& calibration, const Options& options)
    : calibration_(calibration), options_(options) {}

Eigen::Matrix2d GroundMotion::GroundCovariance(const Eigen::Vector2d& point_in_vehicle) const {
  // The image Jacobian of the ground point; its inverse maps isotropic pixel noise onto the
  // ground.
  const Eigen::Matrix3d rotation = calibration_.camera_from_vehicle.rotation.toRotationMatrix();
  const Eigen::Vector3d p = calibration_.camera_from_vehicle * Eigen::Vector3d(point_in_vehicle.x(), point_in_vehicle.y(), 0.0);
  if (p.z() < 1e-3) return Eigen::Matrix2d::Identity() * 1e6;
  Eigen::Matrix2d image_from_ground;
  for (int axis = 0; axis < 2; ++axis) {
    const Eigen::Vector3d dp = rotation.col(axis);
    image_from_ground(0, axis) = calibration_.fx_px * (dp.x() * p.z() - p.x() * dp.z()) / (p.z() * p.z());
    image_from_ground(1, axis) = calibration_.fy_px * (dp.y() * p.z() - p.y() * dp.z()) / (p.z() * p.z());
  }
  const Eigen::Matrix2d information = image_from_ground.transpose() * image_from_ground;
  if (std::abs(information.determinant()) < 1e-18) return Eigen::Matrix2d::Identity() * 1e6;
  return information.inverse();
}

std::vector<GroundPolyline> GroundMotion::Project(const std::vector<submap::Contour>& contours) const {
  const geo::Rigid3d vehicle_from_camera = calibration_.camera_from_vehicle.Inverse();
  const Eigen::Vector2d camera_in_vehicle = vehicle_from_camera.translation.head<2>();
  // Where the ray through the pixel meets the ground, or nothing above the horizon.
  auto on_ground = [&](const Eigen::Vector2d& pixel) -> std::optional<Eigen::Vector2d> {
    const Eigen::Vector3d ray = vehicle_from_camera.rotation *
                                Eigen::Vector3d((pixel.x() - calibration_.cx_px) / calibration_.fx_px,
                                                (pixel.y() - calibration_.cy_px) / calibration_.fy_px, 1.0);
    if (ray.z() > -1e-6) return std::nullopt;
    return camera_in_vehicle + (calibration_.camera_height_m / -ray.z()) * ray.head<2>();
  };

  std::vector<GroundPolyline> out;
  for (const submap::Contour& contour : contours) {
    if (contour.semantic_class == v1::SEMANTIC_CLASS_DRIVABLE_AREA && !options_.use_drivable_area) continue;
    const size_t n = contour.points_px.size();
    if (n < 2) continue;
    std::vector<std::optional<Eigen::Vector2d>> ground(n);
    for (size_t i = 0; i < n; ++i) ground[i] = on_ground(contour.points_px[i]);
    for (GroundPolyline& piece : InRange(contour.semantic_class, contour.closed, ground)) {
      out.push_back(std::move(piece));
    }
  }
  return out;
}

std::vector<GroundPolyline> GroundMotion::InRange(
    submap::SemanticClass semantic_class, bool closed,
    const std::vector<std::optional<Eigen::Vector2d>>& ground) const {
  const size_t n = ground.size();
  if (n < 2) return {};
  // Edges clipped to the range, joined into polylines where they meet.
  const size_t edges = closed ? n : n - 1;
  std::vector<GroundPolyline> pieces;
  bool open_piece = false;
  bool all_kept = true;
  for (size_t i = 0; i < edges; ++i) {
    const std::optional<Eigen::Vector2d>& a = ground[i];
    const std::optional<Eigen::Vector2d>& b = ground[(i + 1) % n];
    Eigen::Vector2d begin = a.value_or(Eigen::Vector2d::Zero());
    Eigen::Vector2d end = b.value_or(Eigen::Vector2d::Zero());
    if (!a || !b || !ClipX(&begin, &end, options_.min_range_m, options_.max_range_m)) {
      all_kept = false;
      open_piece = false;
      continue;
    }
    const bool whole = begin == *a && end == *b;
    if (!open_piece) {
      pieces.push_back({semantic_class, false, {begin}});
    }
    pieces.back().points_in_vehicle_m.push_back(end);
    all_kept = all_kept && whole;
    // A clipped end leaves the range: the next edge starts a new piece.
    open_piece = end == *b;
  }
  if (closed && all_kept && pieces.size() == 1) {
    // The whole outline is in range: closed again (its last point is its first).
    pieces.front().points_in_vehicle_m.pop_back();
    pieces.front().closed = true;
  } else if (closed && pieces.size() > 1 && open_piece &&
             pieces.front().points_in_vehicle_m.front() == *ground[0]) {
    // The last piece runs into the first across the outline's starting point.
    GroundPolyline& last = pieces.back();
    last.points_in_vehicle_m.insert(last.points_in_vehicle_m.end(), pieces.front().points_in_vehicle_m.begin() + 1,
                                    pieces.front().points_in_vehicle_m.end());
    pieces.front() = std::move(last);
    pieces.pop_back();
  }
  return pieces;
}

GroundMotionEstimate GroundMotion::Estimate(const std::vector<GroundPolyline>& a,
                                            const std::vector<GroundPolyline>& b,
                                            const PlanarMotion& initial_b_in_a) const {
  GroundMotionEstimate estimate;
  estimate.b_in_a = initial_b_in_a;

  struct Sample {
    Eigen::Vector2d point_in_b;
    // Unit direction of the edge it lies on, in b.
    Eigen::Vector2d direction_in_b;
    submap::SemanticClass semantic_class;
    // Covariance of its position per px^2 of isotropic noise in the image, m^2.
    Eigen::Matrix2d covariance_in_b;
  };
  std::vector<Sample> samples;
  for (const GroundPolyline& polyline : b) {
    const std::vector<Eigen::Vector2d>& points = polyline.points_in_vehicle_m;
    const size_t n = points.size();
    const size_t edges = polyline.closed ? n : (n > 0 ? n - 1 : 0);
    for (size_t i = 0; i < edges; ++i) {
      const Eigen::Vector2d& begin = points[i];
      const Eigen::Vector2d& end = points[(i + 1) % n];
      const double length_m = (end - begin).norm();
      if (length_m < 1e-6) continue;
      const Eigen::Vector2d direction = (end - begin) / length_m;
      // Both ends of every edge and points between: a short edge (the end of a dash) has
      // samples of its own.
      const int steps = std::max(1, static_cast<int>(std::ceil(length_m / options_.sample_spacing_m)));
      for (int k = 0; k <= steps; ++k) {
        const Eigen::Vector2d point = begin + (end - begin) * (static_cast<double>(k) / steps);
        samples.push_back({point, direction, polyline.semantic_class, GroundCovariance(point)});
      }
    }
  }
  estimate.num_samples = static_cast<int>(samples.size());
  if (samples.size() < static_cast<size_t>(options_.min_inliers)) {
    estimate.reason = absl::StrCat("too few ground samples in b: ", samples.size());
    return estimate;
  }

  const SegmentGrid grid(a, options_.initial_match_distance_m);
  // Residuals are weighted by how far a pixel moves the point on the ground along them (four
  // times as far at twice the distance). A weak
  // prior on the odometry's guess (1 m, 0.1 rad, against samples of 1 px) keeps the steps
  // defined along directions the markings leave open (a solid line says nothing about
  // motion along it).
  const Eigen::Vector3d prior_information(1.0, 1.0, 100.0);
  Eigen::Vector3d x(initial_b_in_a.translation_m.x(), initial_b_in_a.translation_m.y(), initial_b_in_a.yaw_rad);
  const Eigen::Vector3d x0 = x;
  Eigen::Matrix3d information = Eigen::Matrix3d::Zero();
  double sum_squared = 0.0;
  double sum_weighted_squared = 0.0;
  int inliers = 0;
  const int shrink_iterations = std::max(1, options_.max_iterations / 2);
  for (int iteration = 0; iteration < options_.max_iterations; ++iteration) {
    const double t = std::min(1.0, static_cast<double>(iteration) / shrink_iterations);
    const double gate_m = options_.initial_match_distance_m *
                          std::pow(options_.final_match_distance_m / options_.initial_match_distance_m, t);
    const double c = std::cos(x.z());
    const double s = std::sin(x.z());
    Eigen::Matrix3d h = Eigen::Matrix3d::Zero();
    Eigen::Vector3d g = Eigen::Vector3d::Zero();
    sum_squared = 0.0;
    sum_weighted_squared = 0.0;
    inliers = 0;
    for (const Sample& sample : samples) {
      const Eigen::Vector2d& p = sample.point_in_b;
      const Eigen::Vector2d q(c * p.x() - s * p.y() + x.x(), s * p.x() + c * p.y() + x.y());
      const Eigen::Vector2d& d = sample.direction_in_b;
      const auto nearest = grid.Nearest(q, Eigen::Vector2d(c * d.x() - s * d.y(), s * d.x() + c * d.y()),
                                        sample.semantic_class, gate_m);
      if (!nearest) continue;
      // Point to line.
      const Segment& segment = *nearest->second;
      const Eigen::Vector2d direction = segment.end - segment.begin;
      const Eigen::Vector2d normal = Eigen::Vector2d(-direction.y(), direction.x()).normalized();
      const double residual = normal.dot(q - nearest->first);
      const Eigen::Vector2d normal_in_b(c * normal.x() + s * normal.y(), -s * normal.x() + c * normal.y());
      // By b's footprint alone, taken twice. Pixel noise would have a's footprint where the
      // sample matched added instead (farther from a, so larger): measured, that does worse
      // (mean scale error 0.17 % against 0.09 % on 12 Vaduz drives), as the outlines' errors
      // (simplification, jitter) grow more slowly with distance than pixel noise would.
      const double weight = 1.0 / (2.0 * normal_in_b.dot(sample.covariance_in_b * normal_in_b));
      const Eigen::Vector2d dq_dyaw(-s * p.x() - c * p.y(), c * p.x() - s * p.y());
      const Eigen::Vector3d jacobian(normal.x(), normal.y(), normal.dot(dq_dyaw));
      h += weight * jacobian * jacobian.transpose();
      g += weight * jacobian * residual;
      sum_squared += residual * residual;
      sum_weighted_squared += weight * residual * residual;
      ++inliers;
    }
    information = h;
    estimate.iterations = iteration + 1;
    if (inliers < options_.min_inliers) break;
    Eigen::Matrix3d damped = h;
    damped.diagonal() += prior_information;
    Eigen::Vector3d step = -damped.ldlt().solve(g + prior_information.cwiseProduct(x - x0));
    // No step beyond the gate: the matches it was computed from hold only that far (a
    // direction the markings barely observe would otherwise take a long one).
    const double step_m = std::max(step.head<2>().norm(), std::abs(step.z()) * kLeverArmM);
    if (step_m > gate_m) step *= gate_m / step_m;
    x += step;
    if (step.head<2>().norm() < 1e-4 && std::abs(step.z()) < 1e-5 && t >= 1.0) break;
  }

  estimate.b_in_a.translation_m = x.head<2>();
  estimate.b_in_a.yaw_rad = x.z();
  estimate.num_inliers = inliers;
  estimate.rms_residual_m = inliers > 0 ? std::sqrt(sum_squared / inliers) : 0.0;
  if (inliers < options_.min_inliers) {
    estimate.reason = absl::StrCat("too few ground samples matched: ", inliers, " of ", samples.size());
    return estimate;
  }
  // Marginal standard deviation along the direction of travel, with the pixel noise the
  // residuals show.
  const double pixel_sigma_px = std::max(std::sqrt(sum_weighted_squared / inliers), options_.min_pixel_sigma_px);
  Eigen::FullPivLU<Eigen::Matrix3d> lu(information);
  if (!lu.isInvertible()) {
    estimate.forward_sigma_m = std::numeric_limits<double>::infinity();
  } else {
    const Eigen::Matrix2d covariance = pixel_sigma_px * pixel_sigma_px * lu.inverse().topLeftCorner<2, 2>();
    const Eigen::Vector2d forward = initial_b_in_a.translation_m.norm() > 1e-9
                                        ? initial_b_in_a.translation_m.normalized()
                                        : Eigen::Vector2d::UnitX();
    estimate.forward_sigma_m = std::sqrt(std::max(0.0, forward.dot(covariance * forward)));
  }
  if (!std::isfinite(estimate.forward_sigma_m) || estimate.forward_sigma_m <= 0.0) {
    estimate.reason = "motion along the road unobserved: no finite, positive sigma";
    return estimate;
  }
  if (!(estimate.forward_sigma_m <= options_.max_forward_sigma_m)) {
    estimate.reason = absl::StrFormat("motion along the road unobserved: sigma %.3f m (at most %.3f)",
                                      estimate.forward_sigma_m, options_.max_forward_sigma_m);
    return estimate;
  }
  estimate.success = true;
  estimate.reason = absl::StrFormat("%d of %d samples matched, rms %.3f m, forward sigma %.4f m, %d iterations",
                                    inliers, estimate.num_samples, estimate.rms_residual_m, estimate.forward_sigma_m,
                                    estimate.iterations);
  return estimate;
}

}  // namespace semedge::vehicle_sim
