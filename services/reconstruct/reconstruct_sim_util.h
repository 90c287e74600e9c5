#pragma once

// Scoring helpers shared by the end-to-end test (reconstruct_sim_test.cc) and the benchmark
// (tools/bench/reconstruct_bench.cc): the world's ground truth in a tile frame, the ground
// the keyframes saw, and the conversion to eval::Edge. Dashes are scored by eval::DashesFound
// (tools/eval/metrics/dash_recall.h), as semedge-eval scores them.

#include <map>
#include <string>
#include <vector>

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
  // The outlines of the dashes of dashed lines (vehicle_sim::EdgeType::kDash), also in edges.
  std::vector<eval::Edge> dashes;
};
GroundTruthInTile GroundTruth(const vehicle_sim::World& world, const merge::TileFrame& frame);

// The ground each keyframe's camera sees well: a trapezoid 4-18 m ahead of the camera,
// widening to 8 m on either side. It is what the recorder's contours cover, not what the
// reconstruction lifts (ReconstructCore::Options::max_range_m, 12 m): the ground beyond that
// range ahead of a drive's last keyframes counts as seen, and missed.
absl::StatusOr<eval::Coverage> SeenCoverage(const std::map<merge::KeyframeId, geo::Rigid3d>& tile_from_vehicle);

std::vector<eval::Edge> ToEval(const std::vector<ReconstructedEdge>& edges);

}  // namespace semedge::reconstruct::testing
