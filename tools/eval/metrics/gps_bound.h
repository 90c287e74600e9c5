#pragma once

#include <vector>

#include "absl/status/statusor.h"
#include "tools/eval/metrics/coverage.h"
#include "tools/eval/metrics/edge.h"
#include "tools/eval/metrics/edge_sampler.h"

namespace semedge::eval {

// The floor that GPS averaging puts under the absolute error (DESIGN.md, "Evaluation"): the
// mean, over ground-truth samples seen by n >= 1 sessions, of sqrt(2/pi) * sigma / sqrt(n).
// Averaging n independent per-axis biases of sigma leaves a bias of sigma / sqrt(n) per axis;
// its component across a line is normal, and E|N(0, s^2)| = sqrt(2/pi) s. Samples with n = 0
// are skipped. INVALID_ARGUMENT for a negative or non-finite sigma or a negative count,
// FAILED_PRECONDITION when no sample has n >= 1.
//
//   absl::StatusOr<double> bound_m = GpsBound(session_counts, 1.5);
absl::StatusOr<double> GpsBound(const std::vector<int>& session_counts, double sigma_bias_m);

// The session count (Edge::sessions) of every ground-truth sample inside the coverage, sampled
// as EvaluateEdges samples them.
absl::StatusOr<std::vector<int>> GroundTruthSessionCounts(const std::vector<Edge>& ground_truth,
                                                          const Coverage& coverage,
                                                          const EdgeSampler::Options& sampler);

}  // namespace semedge::eval
