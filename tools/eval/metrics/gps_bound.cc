#include "tools/eval/metrics/gps_bound.h"

#include <cmath>
#include <cstddef>
#include <cstdint>

#include "absl/strings/str_cat.h"

namespace semedge::eval {

absl::StatusOr<double> GpsBound(const std::vector<int>& session_counts, double sigma_bias_m) {
  if (!(sigma_bias_m >= 0.0) || !std::isfinite(sigma_bias_m)) {
    return absl::InvalidArgumentError(
        absl::StrCat("sigma_bias_m: ", sigma_bias_m, ", need finite and >= 0"));
  }
  const double scale = std::sqrt(2.0 / M_PI) * sigma_bias_m;
  double sum_m = 0.0;
  int64_t count = 0;
  for (size_t i = 0; i < session_counts.size(); ++i) {
    const int n = session_counts[i];
    if (n < 0) {
      return absl::InvalidArgumentError(absl::StrCat("session_counts[", i, "]: ", n));
    }
    if (n == 0) continue;
    sum_m += scale / std::sqrt(static_cast<double>(n));
    ++count;
  }
  if (count == 0) {
    return absl::FailedPreconditionError(absl::StrCat(
        "no sample seen by a session among ", session_counts.size(), " samples"));
  }
  return sum_m / static_cast<double>(count);
}

absl::StatusOr<std::vector<int>> GroundTruthSessionCounts(const std::vector<Edge>& ground_truth,
                                                          const Coverage& coverage,
                                                          const EdgeSampler::Options& sampler) {
  if (absl::Status status = ValidateEdges(ground_truth, "ground_truth"); !status.ok()) {
    return status;
  }
  absl::StatusOr<EdgeSampler> edge_sampler = EdgeSampler::Create(sampler);
  if (!edge_sampler.ok()) return edge_sampler.status();
  std::vector<int> counts;
  for (const EdgeSample& sample : edge_sampler->SampleEdges(ground_truth, coverage)) {
    counts.push_back(ground_truth[static_cast<size_t>(sample.edge_index)].sessions);
  }
  return counts;
}

}  // namespace semedge::eval
