#include "tools/eval/metrics/edge_accuracy.h"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <set>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "tools/eval/metrics/segment_index.h"

namespace semedge::eval {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

struct Prepared {
  std::vector<std::string> class_names;  // sorted; the index is the class id
  std::vector<int> gt_class_of_edge;
  std::vector<int> rec_class_of_edge;
  std::vector<EdgeSample> gt_samples;   // inside the coverage
  std::vector<EdgeSample> rec_samples;  // inside the coverage
};

std::vector<int> ClassOfEdges(const std::vector<Edge>& edges,
                              const std::vector<std::string>& class_names) {
  std::vector<int> class_of_edge;
  class_of_edge.reserve(edges.size());
  for (const Edge& edge : edges) {
    const auto it = std::lower_bound(class_names.begin(), class_names.end(), edge.edge_class);
    class_of_edge.push_back(static_cast<int>(it - class_names.begin()));
  }
  return class_of_edge;
}

absl::StatusOr<Prepared> Prepare(const std::vector<Edge>& ground_truth,
                                 const std::vector<Edge>& reconstructed,
                                 const Coverage& coverage,
                                 const EdgeEvalOptions& options) {
  if (absl::Status status = options.Validate(); !status.ok()) return status;
  if (absl::Status status = ValidateEdges(ground_truth, "ground_truth"); !status.ok()) {
    return status;
  }
  if (absl::Status status = ValidateEdges(reconstructed, "reconstructed"); !status.ok()) {
    return status;
  }
  absl::StatusOr<EdgeSampler> sampler = EdgeSampler::Create(options.sampler);
  if (!sampler.ok()) return sampler.status();

  Prepared prepared;
  std::set<std::string> names;
  for (const Edge& edge : ground_truth) names.insert(edge.edge_class);
  for (const Edge& edge : reconstructed) names.insert(edge.edge_class);
  prepared.class_names.assign(names.begin(), names.end());
  prepared.gt_class_of_edge = ClassOfEdges(ground_truth, prepared.class_names);
  prepared.rec_class_of_edge = ClassOfEdges(reconstructed, prepared.class_names);
  prepared.gt_samples = sampler->SampleEdges(ground_truth, coverage);
  prepared.rec_samples = sampler->SampleEdges(reconstructed, coverage);
  return prepared;
}

// Running sums of one class (or of all).
struct Tally {
  int64_t num_gt = 0;
  int64_t num_rec = 0;
  int64_t num_matched = 0;
  double gt_length_m = 0.0;
  double rec_length_m = 0.0;
  double sum_abs_vertical_m = 0.0;
  std::vector<int64_t> rec_within;
  std::vector<int64_t> gt_within;
  std::vector<double> errors_m;

  explicit Tally(size_t num_thresholds)
      : rec_within(num_thresholds, 0), gt_within(num_thresholds, 0) {}

  void Add(const Tally& other) {
    num_gt += other.num_gt;
    num_rec += other.num_rec;
    num_matched += other.num_matched;
    gt_length_m += other.gt_length_m;
    rec_length_m += other.rec_length_m;
    sum_abs_vertical_m += other.sum_abs_vertical_m;
    for (size_t k = 0; k < rec_within.size(); ++k) {
      rec_within[k] += other.rec_within[k];
      gt_within[k] += other.gt_within[k];
    }
    errors_m.insert(errors_m.end(), other.errors_m.begin(), other.errors_m.end());
  }
};

// Linear interpolation between order statistics of sorted values, q in [0, 1].
double Percentile(const std::vector<double>& sorted, double q) {
  if (sorted.empty()) return kNaN;
  const double position = q * static_cast<double>(sorted.size() - 1);
  const size_t lo = static_cast<size_t>(std::floor(position));
  const size_t hi = std::min(lo + 1, sorted.size() - 1);
  return sorted[lo] + (position - static_cast<double>(lo)) * (sorted[hi] - sorted[lo]);
}

double Share(int64_t count, int64_t total) {
  return total > 0 ? static_cast<double>(count) / static_cast<double>(total) : kNaN;
}

ClassAccuracy Finish(Tally* tally) {
  ClassAccuracy accuracy;
  for (size_t k = 0; k < tally->rec_within.size(); ++k) {
    const double precision = Share(tally->rec_within[k], tally->num_rec);
    const double recall = Share(tally->gt_within[k], tally->num_gt);
    double f1 = kNaN;
    if (!std::isnan(precision) && !std::isnan(recall)) {
      f1 = precision + recall > 0.0 ? 2.0 * precision * recall / (precision + recall) : 0.0;
    }
    accuracy.precision.push_back(precision);
    accuracy.recall.push_back(recall);
    accuracy.f1.push_back(f1);
  }
  std::vector<double>& errors = tally->errors_m;
  std::sort(errors.begin(), errors.end());
  if (!errors.empty()) {
    double sum = 0.0;
    for (double error : errors) sum += error;
    const double n = static_cast<double>(errors.size());
    accuracy.mean_m = sum / n;
    accuracy.median_m = Percentile(errors, 0.5);
    accuracy.p95_m = Percentile(errors, 0.95);
    accuracy.mean_vertical_m = tally->sum_abs_vertical_m / n;
  }
  accuracy.gt_length_m = tally->gt_length_m;
  accuracy.rec_length_m = tally->rec_length_m;
  accuracy.num_gt_samples = tally->num_gt;
  accuracy.num_rec_samples = tally->num_rec;
  accuracy.num_rec_matched = tally->num_matched;
  accuracy.num_rec_within = tally->rec_within;
  accuracy.num_gt_within = tally->gt_within;
  return accuracy;
}

// Counts a reconstructed sample of `length_m` whose nearest ground truth is `nearest`.
void CountReconstructed(const SegmentIndex::Nearest& nearest, double vertical_m, double length_m,
                        const std::vector<double>& thresholds, Tally* tally) {
  ++tally->num_rec;
  tally->rec_length_m += length_m;
  if (!nearest.found) return;
  ++tally->num_matched;
  tally->errors_m.push_back(nearest.horizontal_m);
  tally->sum_abs_vertical_m += std::abs(vertical_m);
  for (size_t k = 0; k < thresholds.size(); ++k) {
    if (nearest.horizontal_m <= thresholds[k]) ++tally->rec_within[k];
  }
}

// Counts a ground-truth sample of `length_m` whose nearest reconstruction is `nearest`.
void CountGroundTruth(const SegmentIndex::Nearest& nearest, double length_m,
                      const std::vector<double>& thresholds, Tally* tally) {
  ++tally->num_gt;
  tally->gt_length_m += length_m;
  if (!nearest.found) return;
  for (size_t k = 0; k < thresholds.size(); ++k) {
    if (nearest.horizontal_m <= thresholds[k]) ++tally->gt_within[k];
  }
}

// Scores reconstructed samples at `rec_points_m` (one per prepared.rec_samples) against
// `gt_index`, and ground-truth samples against `rec_index`. With `rec_tiles` (the tile of each
// reconstructed sample) and `gt_tile_of` (the tile of a ground-truth sample's position), also
// every class pooled per tile.
EdgeAccuracy Score(const Prepared& prepared,
                   const std::vector<Eigen::Vector3d>& rec_points_m,
                   const std::vector<TileId>* rec_tiles,
                   const TileOfFn& gt_tile_of,
                   const SegmentIndex& gt_index,
                   const SegmentIndex& rec_index,
                   const EdgeEvalOptions& options) {
  const std::vector<double>& thresholds = options.thresholds_m;
  const double max_distance_m = options.max_match_distance_m;
  std::vector<Tally> tallies(prepared.class_names.size(), Tally(thresholds.size()));
  const bool by_tile = rec_tiles != nullptr && gt_tile_of;
  std::map<TileId, Tally> tile_tallies;
  const auto tile_tally = [&](TileId tile) -> Tally& {
    return tile_tallies.try_emplace(tile, thresholds.size()).first->second;
  };

  EdgeAccuracy accuracy;
  accuracy.thresholds_m = thresholds;
  accuracy.class_names = prepared.class_names;
  if (options.export_sample_errors) {
    accuracy.rec_errors.reserve(prepared.rec_samples.size());
    accuracy.gt_errors.reserve(prepared.gt_samples.size());
  }

  for (size_t i = 0; i < prepared.rec_samples.size(); ++i) {
    const EdgeSample& sample = prepared.rec_samples[i];
    const int class_id = prepared.rec_class_of_edge[static_cast<size_t>(sample.edge_index)];
    const Eigen::Vector3d& point_m = rec_points_m[i];
    const SegmentIndex::Nearest nearest = gt_index.FindNearest(point_m, class_id, max_distance_m);
    const double vertical_m = nearest.found ? point_m.z() - nearest.foot_m.z() : kNaN;
    CountReconstructed(nearest, vertical_m, sample.length_m, thresholds, &tallies[static_cast<size_t>(class_id)]);
    if (by_tile) CountReconstructed(nearest, vertical_m, sample.length_m, thresholds, &tile_tally((*rec_tiles)[i]));
    if (options.export_sample_errors) {
      SampleError error;
      if (nearest.found) {
        error.horizontal_m = nearest.horizontal_m;
        error.vertical_m = vertical_m;
      }
      error.point_m = point_m;
      error.class_index = class_id;
      if (rec_tiles != nullptr) error.tile = (*rec_tiles)[i];
      accuracy.rec_errors.push_back(error);
    }
  }

  for (const EdgeSample& sample : prepared.gt_samples) {
    const int class_id = prepared.gt_class_of_edge[static_cast<size_t>(sample.edge_index)];
    const SegmentIndex::Nearest nearest =
        rec_index.FindNearest(sample.point_m, class_id, max_distance_m);
    CountGroundTruth(nearest, sample.length_m, thresholds, &tallies[static_cast<size_t>(class_id)]);
    if (by_tile) CountGroundTruth(nearest, sample.length_m, thresholds, &tile_tally(gt_tile_of(sample.point_m.head<2>())));
    if (options.export_sample_errors) {
      SampleError error;
      if (nearest.found) {
        error.horizontal_m = nearest.horizontal_m;
        error.vertical_m = sample.point_m.z() - nearest.foot_m.z();
      }
      error.point_m = sample.point_m;
      error.class_index = class_id;
      accuracy.gt_errors.push_back(error);
    }
  }

  Tally all(thresholds.size());
  for (const Tally& tally : tallies) all.Add(tally);
  for (size_t c = 0; c < tallies.size(); ++c) {
    accuracy.classes.emplace(prepared.class_names[c], Finish(&tallies[c]));
  }
  accuracy.classes.emplace(std::string(kAllClasses), Finish(&all));
  for (auto& [tile, tally] : tile_tallies) accuracy.tiles.emplace(tile, Finish(&tally));
  return accuracy;
}

std::string FormatValue(double value, int decimals) {
  return std::isnan(value) ? "n/a" : absl::StrFormat("%.*f", decimals, value);
}

}  // namespace

absl::Status EdgeEvalOptions::Validate() const {
  if (absl::Status status = sampler.Validate(); !status.ok()) {
    return absl::InvalidArgumentError(absl::StrCat("sampler.", status.message()));
  }
  if (thresholds_m.empty()) return absl::InvalidArgumentError("thresholds_m: empty");
  for (size_t k = 0; k < thresholds_m.size(); ++k) {
    if (!(thresholds_m[k] > 0.0) || !std::isfinite(thresholds_m[k]) ||
        (k > 0 && !(thresholds_m[k] > thresholds_m[k - 1]))) {
      return absl::InvalidArgumentError(absl::StrCat(
          "thresholds_m[", k, "]: ", thresholds_m[k], ", need positive and increasing"));
    }
  }
  if (!(max_match_distance_m >= thresholds_m.back() && max_match_distance_m <= 1000.0)) {
    return absl::InvalidArgumentError(absl::StrCat("max_match_distance_m: ",
                                                   max_match_distance_m,
                                                   ", need from the largest threshold (",
                                                   thresholds_m.back(),
                                                   ") to 1000"));
  }
  return absl::OkStatus();
}

ClassAccuracy PoolAccuracies(const std::vector<const ClassAccuracy*>& parts, size_t num_thresholds) {
  Tally tally(num_thresholds);
  double sum_error_m = 0.0;
  for (const ClassAccuracy* part : parts) {
    tally.num_gt += part->num_gt_samples;
    tally.num_rec += part->num_rec_samples;
    tally.num_matched += part->num_rec_matched;
    tally.gt_length_m += part->gt_length_m;
    tally.rec_length_m += part->rec_length_m;
    if (part->num_rec_matched > 0) {
      sum_error_m += part->mean_m * static_cast<double>(part->num_rec_matched);
      tally.sum_abs_vertical_m += part->mean_vertical_m * static_cast<double>(part->num_rec_matched);
    }
    for (size_t k = 0; k < num_thresholds && k < part->num_rec_within.size(); ++k) {
      tally.rec_within[k] += part->num_rec_within[k];
      tally.gt_within[k] += part->num_gt_within[k];
    }
  }
  ClassAccuracy pooled = Finish(&tally);
  if (tally.num_matched > 0) {
    const double n = static_cast<double>(tally.num_matched);
    pooled.mean_m = sum_error_m / n;
    pooled.mean_vertical_m = tally.sum_abs_vertical_m / n;
  }
  return pooled;
}

std::string EdgeAccuracy::BriefReport() const {
  std::string report;
  for (const auto& [name, accuracy] : classes) {
    absl::StrAppend(&report, name, ":");
    for (size_t k = 0; k < thresholds_m.size(); ++k) {
      absl::StrAppendFormat(&report,
                            " @%g P %s R %s F1 %s",
                            thresholds_m[k],
                            FormatValue(accuracy.precision[k], 3),
                            FormatValue(accuracy.recall[k], 3),
                            FormatValue(accuracy.f1[k], 3));
    }
    absl::StrAppendFormat(&report,
                          " | mean %s median %s p95 %s vertical %s m | gt %.1f m rec %.1f m"
                          " (%d of %d samples matched)\n",
                          FormatValue(accuracy.mean_m, 4),
                          FormatValue(accuracy.median_m, 4),
                          FormatValue(accuracy.p95_m, 4),
                          FormatValue(accuracy.mean_vertical_m, 4),
                          accuracy.gt_length_m,
                          accuracy.rec_length_m,
                          accuracy.num_rec_matched,
                          accuracy.num_rec_samples);
  }
  return report;
}

absl::StatusOr<EdgeAccuracy> EvaluateEdges(const std::vector<Edge>& ground_truth,
                                           const std::vector<Edge>& reconstructed,
                                           const Coverage& coverage,
                                           const EdgeEvalOptions& options) {
  absl::StatusOr<Prepared> prepared = Prepare(ground_truth, reconstructed, coverage, options);
  if (!prepared.ok()) return prepared.status();
  const int num_classes = static_cast<int>(prepared->class_names.size());
  const double cell_m = options.max_match_distance_m;
  const SegmentIndex gt_index(
      SegmentsOfEdges(ground_truth, prepared->gt_class_of_edge, cell_m), num_classes, cell_m);
  const SegmentIndex rec_index(
      SegmentsOfEdges(reconstructed, prepared->rec_class_of_edge, cell_m), num_classes, cell_m);
  std::vector<Eigen::Vector3d> rec_points_m;
  rec_points_m.reserve(prepared->rec_samples.size());
  for (const EdgeSample& sample : prepared->rec_samples) rec_points_m.push_back(sample.point_m);
  return Score(*prepared, rec_points_m, nullptr, TileOfFn(), gt_index, rec_index, options);
}

absl::Status RelativeEvalOptions::Validate() const {
  if (absl::Status status = eval.Validate(); !status.ok()) {
    return absl::InvalidArgumentError(absl::StrCat("eval.", status.message()));
  }
  if (!tile_of && !(tile_size_m >= 1.0 && tile_size_m <= 1e6)) {
    return absl::InvalidArgumentError(
        absl::StrCat("tile_size_m: ", tile_size_m, ", need 1 to 1e6"));
  }
  if (absl::Status status = alignment.Validate(); !status.ok()) {
    return absl::InvalidArgumentError(absl::StrCat("alignment.", status.message()));
  }
  return absl::OkStatus();
}

namespace {

// The tiling of `options`: theirs, or squares of tile_size_m.
TileOfFn TilingOf(const RelativeEvalOptions& options) {
  return options.tile_of ? options.tile_of : SquareTiles(options.tile_size_m);
}

}  // namespace

absl::StatusOr<RelativeAccuracy> EvaluateEdgesRelative(const std::vector<Edge>& ground_truth,
                                                       const std::vector<Edge>& reconstructed,
                                                       const Coverage& coverage,
                                                       const RelativeEvalOptions& options) {
  if (absl::Status status = options.Validate(); !status.ok()) return status;
  absl::StatusOr<Prepared> prepared =
      Prepare(ground_truth, reconstructed, coverage, options.eval);
  if (!prepared.ok()) return prepared.status();
  const int num_classes = static_cast<int>(prepared->class_names.size());
  const double cell_m = options.eval.max_match_distance_m;
  const SegmentIndex gt_index(
      SegmentsOfEdges(ground_truth, prepared->gt_class_of_edge, cell_m), num_classes, cell_m);
  const TileOfFn tile_of = TilingOf(options);

  const std::vector<EdgeSample>& samples = prepared->rec_samples;
  std::vector<TileId> rec_tiles;
  rec_tiles.reserve(samples.size());
  std::map<TileId, std::vector<size_t>> samples_of_tile;
  for (size_t i = 0; i < samples.size(); ++i) {
    rec_tiles.push_back(tile_of(samples[i].point_m.head<2>()));
    samples_of_tile[rec_tiles.back()].push_back(i);
  }

  RelativeAccuracy result;
  const TileAligner aligner(&gt_index, options.alignment);
  std::vector<Eigen::Vector3d> points_m;
  std::vector<int> class_ids;
  for (const auto& [tile, indices] : samples_of_tile) {
    points_m.clear();
    class_ids.clear();
    for (size_t i : indices) {
      points_m.push_back(samples[i].point_m);
      class_ids.push_back(
          prepared->rec_class_of_edge[static_cast<size_t>(samples[i].edge_index)]);
    }
    TileAlignmentReport report;
    report.tile = tile;
    report.num_samples = static_cast<int64_t>(indices.size());
    report.alignment = aligner.Align(points_m, class_ids);
    if (report.alignment.aligned) {
      result.gt_from_rec[tile] = report.alignment.reference_from_input;
      ++result.num_tiles_aligned;
    } else {
      ++result.num_tiles_unaligned;
    }
    result.tiles.push_back(std::move(report));
  }

  std::vector<Eigen::Vector3d> rec_points_m;
  rec_points_m.reserve(samples.size());
  for (size_t i = 0; i < samples.size(); ++i) {
    const auto it = result.gt_from_rec.find(rec_tiles[i]);
    rec_points_m.push_back(it == result.gt_from_rec.end() ? samples[i].point_m
                                                          : it->second * samples[i].point_m);
  }
  std::vector<SegmentIndex::Segment> rec_segments =
      SegmentsOfEdges(reconstructed, prepared->rec_class_of_edge, cell_m);
  for (SegmentIndex::Segment& segment : rec_segments) {
    const Eigen::Vector2d midpoint_m = 0.5 * (segment.a_m.head<2>() + segment.b_m.head<2>());
    const auto it = result.gt_from_rec.find(tile_of(midpoint_m));
    if (it == result.gt_from_rec.end()) continue;
    segment.a_m = it->second * segment.a_m;
    segment.b_m = it->second * segment.b_m;
  }
  const SegmentIndex rec_index(std::move(rec_segments), num_classes, cell_m);
  result.accuracy = Score(*prepared, rec_points_m, &rec_tiles, tile_of, gt_index, rec_index, options.eval);
  return result;
}

std::vector<Edge> MoveEdgesByTile(const std::vector<Edge>& edges,
                                  const RelativeAccuracy& relative,
                                  const RelativeEvalOptions& options) {
  const TileOfFn tile_of = TilingOf(options);
  std::vector<Edge> moved = edges;
  for (Edge& edge : moved) {
    if (edge.points.empty()) continue;
    const auto it = relative.gt_from_rec.find(tile_of(HorizontalVertexMean(edge)));
    if (it == relative.gt_from_rec.end()) continue;
    for (Eigen::Vector3d& p : edge.points) p = it->second * p;
  }
  return moved;
}

}  // namespace semedge::eval
