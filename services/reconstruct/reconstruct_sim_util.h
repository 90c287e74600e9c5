#pragma once

// Scoring helpers shared by the end-to-end test (reconstruct_sim_test.cc) and the benchmark
// (tools/bench/reconstruct_bench.cc): the world's ground truth in a tile frame, the ground
// the keyframes saw, the conversion to eval::Edge, and the share of dashes found as separate
// outlines.

#include <map>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "absl/status/statusor.h"
#include "clients/vehicle_sim/world/world.h"
#include "common/geo/rigid3.h"
#include "services/merge/merge_types.h"
#include "services/merge/tile_frame.h"
#include "services/reconstruct/reconstruct_types.h"
#include "tools/eval/metrics/coverage.h"
#include "tools/eval/metrics/edge.h"

namespace semedge::reconstruct::testing {

// "lane_marking", "drivable_area", ... as vehicle_sim::EdgeClassName names them.
std::string ClassName(submap::SemanticClass semantic_class);

struct GroundTruthInTile {
  std::vector<eval::Edge> edges;
  // Centroids of the dashes (vehicle_sim::EdgeType::kDash) with their outlines.
  std::vector<std::vector<Eigen::Vector3d>> dashes;
};
GroundTruthInTile GroundTruth(const vehicle_sim::World& world, const merge::TileFrame& frame);

// The ground each keyframe's camera sees well: a trapezoid 4-18 m ahead of the camera,
// widening to 8 m on either side.
absl::StatusOr<eval::Coverage> SeenCoverage(const std::map<merge::KeyframeId, geo::Rigid3d>& tile_from_vehicle);

std::vector<eval::Edge> ToEval(const std::vector<ReconstructedEdge>& edges);

struct DashRecall {
  int seen = 0;       // ground-truth dashes wholly inside the coverage
  int separate = 0;   // found as an outline of their own
  int merged = 0;     // inside an outline that also holds another dash
  int missed = 0;     // inside no outline
  double recall() const { return seen > 0 ? static_cast<double>(separate) / seen : 0.0; }
};
// A seen dash is found separately when its centroid lies inside a closed lane-marking outline
// that holds no other dash's centroid.
DashRecall DashesFound(const GroundTruthInTile& truth,
                       const eval::Coverage& seen,
                       const std::vector<ReconstructedEdge>& edges);

}  // namespace semedge::reconstruct::testing
