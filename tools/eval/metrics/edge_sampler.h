#pragma once

#include <vector>

#include <Eigen/Core>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "tools/eval/metrics/coverage.h"
#include "tools/eval/metrics/edge.h"

namespace semedge::eval {

// A point on an edge, standing for `length_m` of its polyline.
struct EdgeSample {
  Eigen::Vector3d point_m = Eigen::Vector3d::Zero();
  // Index of the edge in the list that was sampled.
  int edge_index = 0;
  double length_m = 0.0;
};

// Samples polylines evenly along their 3D arc length: a polyline of length L is cut into
// n = ceil(L / spacing_m) equal pieces and sampled at their midpoints, so samples are at most
// spacing_m apart, every sample stands for L / n and the lengths add up to L exactly. A closed
// polyline includes its closing segment. Only samples inside the coverage are kept.
//
//   absl::StatusOr<EdgeSampler> sampler = EdgeSampler::Create(EdgeSampler::Options());
//   std::vector<EdgeSample> samples = sampler->SampleEdges(edges, Coverage::Everywhere());
class EdgeSampler {
 public:
  struct Options {
    // Largest arc length between consecutive samples, metres.
    double spacing_m = 0.05;

    absl::Status Validate() const;
  };

  static absl::StatusOr<EdgeSampler> Create(Options options);

  // Appends the samples of `edge` inside `coverage`, tagged with `edge_index`.
  void SampleEdge(const Edge& edge,
                  int edge_index,
                  const Coverage& coverage,
                  std::vector<EdgeSample>* samples) const;
  std::vector<EdgeSample> SampleEdges(const std::vector<Edge>& edges,
                                      const Coverage& coverage) const;

  const Options& options() const { return options_; }

 private:
  explicit EdgeSampler(Options options) : options_(options) {}

  Options options_;
};

}  // namespace semedge::eval
