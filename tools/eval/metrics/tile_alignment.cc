#include "tools/eval/metrics/tile_alignment.h"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>
#include <map>

#include <Eigen/Cholesky>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace semedge::eval {
namespace {

Eigen::Vector2d Perp(const Eigen::Vector2d& v) { return Eigen::Vector2d(-v.y(), v.x()); }

struct Correspondence {
  Eigen::Vector2d point_m;   // the transformed input point
  Eigen::Vector2d target_m;  // its nearest reference point
  Eigen::Vector2d normal;    // unit direction from the reference to the point
  double distance_m;
};

}  // namespace

Eigen::Matrix2d Rigid2d::Rotation() const {
  const double c = std::cos(yaw_rad);
  const double s = std::sin(yaw_rad);
  Eigen::Matrix2d rotation;
  rotation << c, -s, s, c;
  return rotation;
}

Eigen::Vector2d Rigid2d::operator*(const Eigen::Vector2d& point) const {
  return Rotation() * point + translation_m;
}

Eigen::Vector3d Rigid2d::operator*(const Eigen::Vector3d& point) const {
  const Eigen::Vector2d xy = *this * Eigen::Vector2d(point.head<2>());
  return Eigen::Vector3d(xy.x(), xy.y(), point.z());
}

Rigid2d Rigid2d::operator*(const Rigid2d& other) const {
  return Rigid2d{yaw_rad + other.yaw_rad, Rotation() * other.translation_m + translation_m};
}

Rigid2d Rigid2d::Inverse() const {
  return Rigid2d{-yaw_rad, -(Rotation().transpose() * translation_m)};
}

absl::StatusOr<Rigid2d> Procrustes2d(const std::vector<Eigen::Vector2d>& points_in_a,
                                     const std::vector<Eigen::Vector2d>& points_in_b) {
  if (points_in_a.empty() || points_in_a.size() != points_in_b.size()) {
    return absl::InvalidArgumentError(absl::StrCat("points: ", points_in_a.size(), " and ",
                                                   points_in_b.size(), ", need equal and > 0"));
  }
  const double n = static_cast<double>(points_in_a.size());
  Eigen::Vector2d mean_a = Eigen::Vector2d::Zero();
  Eigen::Vector2d mean_b = Eigen::Vector2d::Zero();
  for (size_t i = 0; i < points_in_a.size(); ++i) {
    mean_a += points_in_a[i];
    mean_b += points_in_b[i];
  }
  mean_a /= n;
  mean_b /= n;
  double dot = 0.0;
  double cross = 0.0;
  for (size_t i = 0; i < points_in_a.size(); ++i) {
    const Eigen::Vector2d a = points_in_a[i] - mean_a;
    const Eigen::Vector2d b = points_in_b[i] - mean_b;
    dot += a.dot(b);
    cross += a.x() * b.y() - a.y() * b.x();
  }
  Rigid2d b_from_a;
  b_from_a.yaw_rad = (dot == 0.0 && cross == 0.0) ? 0.0 : std::atan2(cross, dot);
  b_from_a.translation_m = mean_b - b_from_a.Rotation() * mean_a;
  return b_from_a;
}

absl::StatusOr<TileAlignedErrors> TileAlignedPointErrors(const std::vector<Eigen::Vector2d>& reference,
                                                         const std::vector<Eigen::Vector2d>& estimate,
                                                         const TileOfFn& tile_of, int min_points) {
  if (reference.size() != estimate.size()) {
    return absl::InvalidArgumentError(
        absl::StrCat("points: ", reference.size(), " references and ", estimate.size(), " estimates, need equal"));
  }
  if (min_points < 2) return absl::InvalidArgumentError(absl::StrCat("min_points: ", min_points, ", need >= 2"));
  std::map<TileId, std::vector<size_t>> tiles;
  for (size_t i = 0; i < reference.size(); ++i) tiles[tile_of(reference[i])].push_back(i);
  TileAlignedErrors result;
  std::vector<double> error_of_point(reference.size(), -1.0);
  for (const auto& [tile, members] : tiles) {
    if (static_cast<int>(members.size()) < min_points) {
      result.num_points_left_out += static_cast<int64_t>(members.size());
      continue;
    }
    std::vector<Eigen::Vector2d> from;
    std::vector<Eigen::Vector2d> to;
    for (const size_t i : members) {
      from.push_back(estimate[i]);
      to.push_back(reference[i]);
    }
    const Rigid2d reference_from_estimate = *Procrustes2d(from, to);
    TileAlignedErrors::Tile summary;
    summary.tile = tile;
    summary.num_points = static_cast<int64_t>(members.size());
    for (size_t k = 0; k < members.size(); ++k) {
      const double error_m = (reference_from_estimate * from[k] - to[k]).norm();
      error_of_point[members[k]] = error_m;
      summary.mean_m += error_m / static_cast<double>(members.size());
      summary.max_m = std::max(summary.max_m, error_m);
    }
    result.tiles.push_back(summary);
    ++result.num_tiles;
  }
  for (const double error_m : error_of_point) {
    if (error_m >= 0.0) result.errors_m.push_back(error_m);
  }
  return result;
}

TileOfFn SquareTiles(double tile_size_m) {
  return [tile_size_m](const Eigen::Vector2d& point_m) {
    constexpr double kLo = std::numeric_limits<int32_t>::min();
    constexpr double kHi = std::numeric_limits<int32_t>::max();
    const double fx = std::floor(point_m.x() / tile_size_m);
    const double fy = std::floor(point_m.y() / tile_size_m);
    const int32_t ix = std::isfinite(fx) ? static_cast<int32_t>(std::clamp(fx, kLo, kHi)) : 0;
    const int32_t iy = std::isfinite(fy) ? static_cast<int32_t>(std::clamp(fy, kLo, kHi)) : 0;
    return SquareTileId(ix, iy);
  };
}

TileId SquareTileId(int32_t ix, int32_t iy) {
  const uint64_t packed = (static_cast<uint64_t>(static_cast<uint32_t>(ix)) << 32) |
                          static_cast<uint64_t>(static_cast<uint32_t>(iy));
  return TileId{static_cast<int64_t>(packed)};
}

void SquareTileIndices(TileId tile, int32_t* ix, int32_t* iy) {
  const uint64_t packed = static_cast<uint64_t>(tile.value);
  *ix = static_cast<int32_t>(static_cast<uint32_t>(packed >> 32));
  *iy = static_cast<int32_t>(static_cast<uint32_t>(packed & 0xffffffffULL));
}

absl::Status TileAligner::Options::Validate() const {
  if (!(gate_m > 0.0 && gate_m <= 1000.0)) {
    return absl::InvalidArgumentError(absl::StrCat("gate_m: ", gate_m, ", need (0, 1000]"));
  }
  if (max_iterations < 1 || max_iterations > 1000) {
    return absl::InvalidArgumentError(
        absl::StrCat("max_iterations: ", max_iterations, ", need 1 to 1000"));
  }
  if (!(convergence_m > 0.0)) {
    return absl::InvalidArgumentError(absl::StrCat("convergence_m: ", convergence_m, ", need > 0"));
  }
  if (min_correspondences < 3) {
    return absl::InvalidArgumentError(
        absl::StrCat("min_correspondences: ", min_correspondences, ", need >= 3"));
  }
  if (max_points < min_correspondences) {
    return absl::InvalidArgumentError(
        absl::StrCat("max_points: ", max_points, ", need >= min_correspondences"));
  }
  return absl::OkStatus();
}

TileAligner::TileAligner(const SegmentIndex* reference, Options options)
    : reference_(reference), options_(options) {}

TileAligner::Summary TileAligner::Align(const std::vector<Eigen::Vector3d>& points_m,
                                        const std::vector<int>& class_ids) const {
  Summary summary;
  const size_t n = std::min(points_m.size(), class_ids.size());
  const size_t stride =
      std::max<size_t>(1, (n + static_cast<size_t>(options_.max_points) - 1) /
                              static_cast<size_t>(options_.max_points));
  std::vector<size_t> used;
  for (size_t i = 0; i < n; i += stride) used.push_back(i);
  summary.num_points = static_cast<int64_t>(used.size());

  std::vector<Correspondence> matches;
  // Correspondences of the points under `reference_from_input`; returns their sum of squares.
  const auto correspond = [&](const Rigid2d& reference_from_input) {
    matches.clear();
    double sum_squared = 0.0;
    const Eigen::Matrix2d rotation = reference_from_input.Rotation();
    for (size_t i : used) {
      Eigen::Vector3d point = points_m[i];
      point.head<2>() = rotation * points_m[i].head<2>() + reference_from_input.translation_m;
      const SegmentIndex::Nearest nearest =
          reference_->FindNearest(point, class_ids[i], options_.gate_m);
      if (!nearest.found) continue;
      const Eigen::Vector2d offset = point.head<2>() - nearest.foot_m.head<2>();
      const double distance_m = offset.norm();
      const Eigen::Vector2d normal = distance_m > 1e-12 ? Eigen::Vector2d(offset / distance_m)
                                                        : nearest.normal;
      matches.push_back({point.head<2>(), nearest.foot_m.head<2>(), normal, distance_m});
      sum_squared += distance_m * distance_m;
    }
    return sum_squared;
  };
  const auto rms = [&](double sum_squared) {
    return matches.empty() ? 0.0 : std::sqrt(sum_squared / static_cast<double>(matches.size()));
  };

  Rigid2d reference_from_input;
  for (int iteration = 0; iteration < options_.max_iterations; ++iteration) {
    const double sum_squared = correspond(reference_from_input);
    if (iteration == 0) {
      summary.num_correspondences_before = static_cast<int64_t>(matches.size());
      summary.rms_before_m = rms(sum_squared);
    }
    if (matches.size() < static_cast<size_t>(options_.min_correspondences)) {
      if (iteration == 0) {
        summary.message = absl::StrCat(matches.size(), " correspondences within ",
                                       options_.gate_m, " m, need ",
                                       options_.min_correspondences);
        summary.num_correspondences_after = summary.num_correspondences_before;
        summary.rms_after_m = summary.rms_before_m;
        return summary;
      }
      break;
    }

    Rigid2d update;
    if (options_.point_to_line) {
      Eigen::Vector2d centroid = Eigen::Vector2d::Zero();
      for (const Correspondence& match : matches) centroid += match.point_m;
      centroid /= static_cast<double>(matches.size());
      // Residual r = n . (q - target); update q' = R(d_yaw) (q - c) + c + d_t; at zero the
      // Jacobian is [n . perp(q - c), n^T].
      Eigen::Matrix3d normal_matrix = Eigen::Matrix3d::Zero();
      Eigen::Vector3d gradient = Eigen::Vector3d::Zero();
      for (const Correspondence& match : matches) {
        const Eigen::Vector3d jacobian(match.normal.dot(Perp(match.point_m - centroid)),
                                       match.normal.x(),
                                       match.normal.y());
        const double residual = match.normal.dot(match.point_m - match.target_m);
        normal_matrix += jacobian * jacobian.transpose();
        gradient += jacobian * residual;
      }
      const double damping = 1e-9 * normal_matrix.trace() + 1e-12;
      normal_matrix.diagonal().array() += damping;
      const Eigen::Vector3d delta = -normal_matrix.ldlt().solve(gradient);
      Rigid2d rotation_about_centroid;
      rotation_about_centroid.yaw_rad = delta.x();
      rotation_about_centroid.translation_m =
          centroid - rotation_about_centroid.Rotation() * centroid + delta.tail<2>();
      update = rotation_about_centroid;
    } else {
      std::vector<Eigen::Vector2d> from;
      std::vector<Eigen::Vector2d> to;
      from.reserve(matches.size());
      to.reserve(matches.size());
      for (const Correspondence& match : matches) {
        from.push_back(match.point_m);
        to.push_back(match.target_m);
      }
      update = *Procrustes2d(from, to);
    }
    reference_from_input = update * reference_from_input;
    summary.iterations = iteration + 1;

    double largest_move_m = 0.0;
    for (const Correspondence& match : matches) {
      largest_move_m = std::max(largest_move_m, (update * match.point_m - match.point_m).norm());
    }
    if (largest_move_m < options_.convergence_m) {
      summary.converged = true;
      break;
    }
  }

  const double sum_squared = correspond(reference_from_input);
  summary.aligned = true;
  summary.reference_from_input = reference_from_input;
  summary.num_correspondences_after = static_cast<int64_t>(matches.size());
  summary.rms_after_m = rms(sum_squared);
  summary.message = absl::StrFormat("yaw %.6f deg, translation (%.4f, %.4f) m, %d iterations%s",
                                    reference_from_input.yaw_rad * 180.0 / M_PI,
                                    reference_from_input.translation_m.x(),
                                    reference_from_input.translation_m.y(),
                                    summary.iterations,
                                    summary.converged ? "" : ", not converged");
  return summary;
}

}  // namespace semedge::eval
