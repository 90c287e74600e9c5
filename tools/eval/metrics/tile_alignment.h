#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "tools/eval/metrics/segment_index.h"

namespace semedge::eval {

// A rigid transform of the horizontal plane, b_from_a: p_b = R(yaw_rad) p_a + translation_m.
struct Rigid2d {
  double yaw_rad = 0.0;
  Eigen::Vector2d translation_m = Eigen::Vector2d::Zero();

  Eigen::Matrix2d Rotation() const;
  Eigen::Vector2d operator*(const Eigen::Vector2d& point) const;
  // Rotates and translates x, y; keeps z.
  Eigen::Vector3d operator*(const Eigen::Vector3d& point) const;
  Rigid2d operator*(const Rigid2d& other) const;
  Rigid2d Inverse() const;
};

// Closed-form least-squares rigid transform b_from_a minimizing sum |R a_i + t - b_i|^2 (the
// 2D case of Umeyama 1991, "Least-squares estimation of transformation parameters between two
// point patterns", eqs. 34-42: with centred points, yaw = atan2(sum a x b, sum a . b)).
// INVALID_ARGUMENT for empty or differently sized inputs.
absl::StatusOr<Rigid2d> Procrustes2d(const std::vector<Eigen::Vector2d>& points_in_a,
                                     const std::vector<Eigen::Vector2d>& points_in_b);

// Tiles for the relative evaluation. A tile id is opaque to the evaluation; SquareTiles packs
// the grid indices (ix, iy) of a square grid anchored at the local origin.
struct TileId {
  int64_t value = 0;

  bool operator==(const TileId& other) const { return value == other.value; }
  bool operator!=(const TileId& other) const { return value != other.value; }
  bool operator<(const TileId& other) const { return value < other.value; }
};

using TileOfFn = std::function<TileId(const Eigen::Vector2d& point_m)>;

TileOfFn SquareTiles(double tile_size_m);
TileId SquareTileId(int32_t ix, int32_t iy);
void SquareTileIndices(TileId tile, int32_t* ix, int32_t* iy);

// Horizontal errors of estimated points after the best rigid 2D alignment of each tile's
// points onto their references (Procrustes2d): the shape of a trajectory within each tile,
// free of the offset and turn the tile has as a whole. Point i belongs to the tile of
// reference[i]; tiles with fewer than min_points points are left out.
struct TileAlignedErrors {
  // One error per point of a kept tile, metres, in the order of the input points.
  std::vector<double> errors_m;
  int num_tiles = 0;
  int64_t num_points_left_out = 0;
  // Per kept tile, sorted by tile id: its points and their mean and largest error.
  struct Tile {
    TileId tile;
    int64_t num_points = 0;
    double mean_m = 0.0;
    double max_m = 0.0;
  };
  std::vector<Tile> tiles;
};
absl::StatusOr<TileAlignedErrors> TileAlignedPointErrors(const std::vector<Eigen::Vector2d>& reference,
                                                         const std::vector<Eigen::Vector2d>& estimate,
                                                         const TileOfFn& tile_of, int min_points);

// Rigidly aligns points in the horizontal plane onto reference segments of the same class,
// ICP-style: each iteration takes for every point the nearest reference segment within the
// gate and solves for the rigid update, rotating about the centroid of the current points.
// Point-to-line (default) minimizes the squared point-to-line distances by Gauss-Newton (the
// linearized point-to-plane ICP of Chen and Medioni 1992, in 2D) and converges in a few
// iterations; point-to-point takes the nearest points as fixed targets and solves each step
// with Procrustes2d, which converges linearly along straight edges. A straight edge leaves
// the slide along itself unobserved; a tiny damping keeps that component at zero.
//
//   TileAligner aligner(&gt_index, TileAligner::Options());
//   TileAligner::Summary summary = aligner.Align(points_m, class_ids);
//   if (summary.aligned) aligned_point = summary.reference_from_input * point;
class TileAligner {
 public:
  struct Options {
    // Largest horizontal distance of a correspondence, metres. Must exceed the expected
    // misalignment (GPS bias) but stay below half the spacing of parallel edges of a class.
    double gate_m = 2.0;
    // Upper bound on ICP iterations.
    int max_iterations = 30;
    // Stop when an update moves no point by more than this, metres.
    double convergence_m = 1e-7;
    // Fewer correspondences than this leave the tile unaligned (identity).
    int min_correspondences = 20;
    // At most this many points take part (evenly strided), for speed; all are evaluated.
    int max_points = 20000;
    // Point-to-line Gauss-Newton; false for point-to-point with Procrustes2d.
    bool point_to_line = true;

    absl::Status Validate() const;
  };

  struct Summary {
    // False when there were too few correspondences; reference_from_input is then identity.
    bool aligned = false;
    bool converged = false;
    int iterations = 0;
    int64_t num_points = 0;
    // Correspondences within the gate before and after alignment.
    int64_t num_correspondences_before = 0;
    int64_t num_correspondences_after = 0;
    // RMS horizontal distance of the correspondences before and after, metres.
    double rms_before_m = 0.0;
    double rms_after_m = 0.0;
    Rigid2d reference_from_input;
    std::string message;
  };

  // `reference` must outlive the aligner; options must pass Validate().
  TileAligner(const SegmentIndex* reference, Options options);

  // class_ids[i] is the class of points_m[i] (ids of the reference index).
  Summary Align(const std::vector<Eigen::Vector3d>& points_m,
                const std::vector<int>& class_ids) const;

 private:
  const SegmentIndex* reference_;
  Options options_;
};

}  // namespace semedge::eval
