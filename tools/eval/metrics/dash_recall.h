#pragma once

#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "tools/eval/metrics/coverage.h"
#include "tools/eval/metrics/edge.h"

namespace semedge::eval {

// Whether the map keeps the dashes of dashed lines apart: each dash should come back as a
// closed outline of its own, neither lost nor fused with its neighbours.
//
// A reconstructed outline (a closed edge of marking_class) holds a dash when the dash's centre
// (the mean of its vertices) lies inside it or within tolerance_m of its boundary. A ground-truth
// dash counts (is seen) when all its points lie inside the coverage; it is found separately when
// some outline holds it and no other dash (of all those given, seen or not), merged when every
// outline that holds it holds another dash too, and missed when no outline holds it.
//
//   absl::StatusOr<DashRecall> dashes = DashesFound(truth_dashes, map_edges, seen, {});
//   if (dashes.ok()) std::cout << dashes->separate << " of " << dashes->seen;
struct DashRecallOptions {
  // Metres. It forgives an outline a small offset from the truth (a centre just outside a
  // 15 cm wide outline), and stays far below the gaps between dashes and the spacing of lines,
  // so that no outline holds a neighbouring dash by the tolerance alone.
  double tolerance_m = 0.25;
  // The class (Edge::edge_class) of the reconstructed outlines that may hold dashes.
  std::string marking_class = "lane_marking";

  absl::Status Validate() const;
};

struct DashRecall {
  int seen = 0;      // ground-truth dashes wholly inside the coverage
  int separate = 0;  // held by an outline that holds no other dash
  int merged = 0;    // held only by outlines that hold other dashes too
  int missed = 0;    // held by no outline
  // separate / seen; NaN when no dash was seen.
  double recall() const;
};

// INVALID_ARGUMENT naming the field for invalid edges (ValidateEdges), a dash that is not
// closed or has fewer than 3 points ("dashes[4]: not closed"), or invalid options.
absl::StatusOr<DashRecall> DashesFound(const std::vector<Edge>& dashes,
                                       const std::vector<Edge>& reconstructed,
                                       const Coverage& coverage,
                                       const DashRecallOptions& options);

}  // namespace semedge::eval
