#pragma once

#include <cstdint>
#include <limits>
#include <map>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "tools/eval/metrics/coverage.h"
#include "tools/eval/metrics/edge.h"
#include "tools/eval/metrics/edge_sampler.h"
#include "tools/eval/metrics/tile_alignment.h"

namespace semedge::eval {

// Edge accuracy as defined in DESIGN.md "Evaluation (definitions)". Both sets are sampled
// (EdgeSampler, 5 cm) and only samples inside the coverage are scored; their nearest edges
// are searched among all edges of the other set, so a sample near the border of the coverage
// still finds its match just outside it. Distances are horizontal; a match is within t when
// the distance is <= t.
//
// - precision@t: share of reconstructed samples within t of a ground-truth edge of the same
//   class; recall@t: share of ground-truth samples within t of a reconstructed edge of the
//   same class; F1@t their harmonic mean.
// - mean / median / p95 horizontal error and mean |vertical error| (at the nearest point) are
//   taken over the reconstructed samples that have a ground-truth edge of their class within
//   max_match_distance_m ("matched"); the others (spurious edges) only lower the precision.
//   The percentiles interpolate linearly between order statistics (numpy's default).
// - gt_length_m / rec_length_m: edge length inside the coverage.
// "all" pools the samples of every class (matching stays within a class).
//
//   absl::StatusOr<EdgeAccuracy> accuracy =
//       EvaluateEdges(ground_truth, reconstructed, coverage, EdgeEvalOptions());
//   if (accuracy.ok()) std::cout << accuracy->BriefReport();
struct EdgeEvalOptions {
  EdgeSampler::Options sampler;
  // Distance thresholds t of precision@t / recall@t, metres, increasing.
  std::vector<double> thresholds_m = {0.05, 0.1, 0.2, 0.5};
  // Largest distance of a match, metres: errors beyond it are left out of mean / median /
  // p95 / vertical. At least the largest threshold; it is also the grid cell of the index.
  double max_match_distance_m = 2.0;
  // Fill EdgeAccuracy::rec_errors and gt_errors (one entry per sample, for histograms).
  bool export_sample_errors = false;

  absl::Status Validate() const;
};

struct ClassAccuracy {
  // Per threshold of EdgeAccuracy::thresholds_m. NaN where undefined: precision without
  // reconstructed samples, recall without ground-truth samples, F1 where either is NaN.
  std::vector<double> precision;
  std::vector<double> recall;
  std::vector<double> f1;
  // Horizontal error of matched reconstructed samples, metres; NaN without matches.
  double mean_m = std::numeric_limits<double>::quiet_NaN();
  double median_m = std::numeric_limits<double>::quiet_NaN();
  double p95_m = std::numeric_limits<double>::quiet_NaN();
  // Mean |z_reconstructed - z_ground_truth| at the nearest point, matched samples, metres.
  double mean_vertical_m = std::numeric_limits<double>::quiet_NaN();
  double gt_length_m = 0.0;
  double rec_length_m = 0.0;
  int64_t num_gt_samples = 0;
  int64_t num_rec_samples = 0;
  // Reconstructed samples within max_match_distance_m of a ground-truth edge of their class.
  int64_t num_rec_matched = 0;
  // Per threshold: reconstructed samples within it of the ground truth, and ground-truth
  // samples within it of the reconstruction (precision and recall are their shares).
  std::vector<int64_t> num_rec_within;
  std::vector<int64_t> num_gt_within;
};

// One sample's distance to the other set, for histograms.
struct SampleError {
  // The sample as scored (after alignment in the relative evaluation).
  Eigen::Vector3d point_m = Eigen::Vector3d::Zero();
  // Index into EdgeAccuracy::class_names.
  int class_index = 0;
  // To the nearest edge of the same class in the other set; +infinity beyond
  // max_match_distance_m.
  double horizontal_m = std::numeric_limits<double>::infinity();
  // Signed z_sample - z_other at the nearest point; NaN when unmatched.
  double vertical_m = std::numeric_limits<double>::quiet_NaN();
  // The sample's tile in the relative evaluation, else 0.
  TileId tile;
};

struct EdgeAccuracy {
  std::vector<double> thresholds_m;
  // Every class present in either set, plus "all".
  std::map<std::string, ClassAccuracy> classes;
  // Class names by index (for SampleError::class_index), sorted.
  std::vector<std::string> class_names;
  // With EdgeEvalOptions::export_sample_errors: reconstructed samples against the ground
  // truth (precision side) and ground-truth samples against the reconstruction (recall side).
  std::vector<SampleError> rec_errors;
  std::vector<SampleError> gt_errors;
  // The relative evaluation's accuracy of each tile, every class pooled: a reconstructed sample
  // counts in the tile it was aligned with, a ground-truth sample in the tile that holds it.
  // Empty in the absolute evaluation.
  std::map<TileId, ClassAccuracy> tiles;

  const ClassAccuracy& all() const { return classes.at(std::string(kAllClasses)); }
  // One line per class: P/R/F1 at each threshold, errors and lengths.
  std::string BriefReport() const;
};

// The accuracy of the samples of `parts` together (e.g. of several tiles of
// EdgeAccuracy::tiles, or classes, all scored at the same thresholds): shares, F1, the mean
// errors and lengths. Median and p95 need the samples themselves and are NaN. Parts without
// samples add nothing; none at all give NaN shares, as EvaluateEdges does.
ClassAccuracy PoolAccuracies(const std::vector<const ClassAccuracy*>& parts, size_t num_thresholds);

absl::StatusOr<EdgeAccuracy> EvaluateEdges(const std::vector<Edge>& ground_truth,
                                           const std::vector<Edge>& reconstructed,
                                           const Coverage& coverage,
                                           const EdgeEvalOptions& options);

// "Relative" accuracy: the shape of the map free of the global (GPS) offset. The reconstructed
// samples are grouped by tile (a callback, or a square grid of tile_size_m in the local
// frame); each tile is rigidly aligned in the horizontal plane onto the ground truth
// (TileAligner) and then scored exactly as EvaluateEdges does. Reconstructed segments used for
// recall move with the tile of their midpoint; z is left as it is. Tiles with too few
// correspondences keep the identity and are still scored. Coverage is tested at the
// unaligned positions.
struct RelativeEvalOptions {
  EdgeEvalOptions eval;
  // Side of the square tiles, metres, when tile_of is empty.
  double tile_size_m = 400.0;
  // Optional tile of a point of the local frame, e.g. the web-mercator processing tile.
  TileOfFn tile_of;
  TileAligner::Options alignment;

  absl::Status Validate() const;
};

struct TileAlignmentReport {
  TileId tile;
  // Reconstructed samples of the tile inside the coverage.
  int64_t num_samples = 0;
  TileAligner::Summary alignment;
};

struct RelativeAccuracy {
  EdgeAccuracy accuracy;
  // Sorted by tile id.
  std::vector<TileAlignmentReport> tiles;
  int num_tiles_aligned = 0;
  int num_tiles_unaligned = 0;
  // The alignment of every aligned tile.
  std::map<TileId, Rigid2d> gt_from_rec;
};

absl::StatusOr<RelativeAccuracy> EvaluateEdgesRelative(const std::vector<Edge>& ground_truth,
                                                       const std::vector<Edge>& reconstructed,
                                                       const Coverage& coverage,
                                                       const RelativeEvalOptions& options);

// `edges` moved by the alignments of `relative`, each edge whole by the tile of the mean of its
// vertices (edges of unaligned tiles stay as they are): for small outlines such as dashes,
// which should not be torn apart at a tile border. `options` are those `relative` was
// computed with (their tiling).
std::vector<Edge> MoveEdgesByTile(const std::vector<Edge>& edges,
                                  const RelativeAccuracy& relative,
                                  const RelativeEvalOptions& options);

}  // namespace semedge::eval
