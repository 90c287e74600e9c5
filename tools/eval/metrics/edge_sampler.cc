#include "tools/eval/metrics/edge_sampler.h"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>

#include "absl/strings/str_cat.h"

namespace semedge::eval {

absl::Status EdgeSampler::Options::Validate() const {
  // The upper bound keeps the sample count of a long edge sane; 0.001 m keeps 100 km of
  // edges below 1e8 samples.
  if (!(spacing_m >= 0.001 && spacing_m <= 1000.0)) {
    return absl::InvalidArgumentError(
        absl::StrCat("spacing_m: ", spacing_m, ", need 0.001 to 1000"));
  }
  return absl::OkStatus();
}

absl::StatusOr<EdgeSampler> EdgeSampler::Create(Options options) {
  if (absl::Status status = options.Validate(); !status.ok()) return status;
  return EdgeSampler(options);
}

void EdgeSampler::SampleEdge(const Edge& edge,
                             int edge_index,
                             const Coverage& coverage,
                             std::vector<EdgeSample>* samples) const {
  const size_t num_points = edge.points.size();
  const double length_m = PolylineLengthM(edge);
  if (num_points < 2 || !(length_m > 0.0)) return;
  const size_t num_segments = edge.closed ? num_points : num_points - 1;
  // The small slack keeps L = k * spacing from becoming k + 1 pieces by rounding.
  const int64_t n = std::max<int64_t>(
      1, static_cast<int64_t>(std::ceil(length_m / options_.spacing_m - 1e-9)));
  const double step_m = length_m / static_cast<double>(n);

  size_t segment = 0;
  double segment_start_m = 0.0;
  double segment_length_m = (edge.points[1] - edge.points[0]).norm();
  for (int64_t k = 0; k < n; ++k) {
    const double s_m = (static_cast<double>(k) + 0.5) * step_m;
    while (s_m > segment_start_m + segment_length_m && segment + 1 < num_segments) {
      segment_start_m += segment_length_m;
      ++segment;
      segment_length_m =
          (edge.points[(segment + 1) % num_points] - edge.points[segment]).norm();
    }
    const Eigen::Vector3d& a = edge.points[segment];
    const Eigen::Vector3d& b = edge.points[(segment + 1) % num_points];
    const double t =
        segment_length_m > 0.0 ? std::clamp((s_m - segment_start_m) / segment_length_m, 0.0, 1.0)
                               : 0.0;
    const Eigen::Vector3d point_m = a + t * (b - a);
    if (!coverage.Contains(point_m.head<2>())) continue;
    samples->push_back({point_m, edge_index, step_m});
  }
}

std::vector<EdgeSample> EdgeSampler::SampleEdges(const std::vector<Edge>& edges,
                                                 const Coverage& coverage) const {
  std::vector<EdgeSample> samples;
  double total_length_m = 0.0;
  for (const Edge& edge : edges) total_length_m += PolylineLengthM(edge);
  samples.reserve(static_cast<size_t>(total_length_m / options_.spacing_m) + edges.size());
  for (size_t i = 0; i < edges.size(); ++i) {
    SampleEdge(edges[i], static_cast<int>(i), coverage, &samples);
  }
  return samples;
}

}  // namespace semedge::eval
