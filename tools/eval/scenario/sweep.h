// Accuracy against the number of sessions: the same scenario run with each session count,
// beside the GPS-averaging bound (the absolute error cannot beat it).
//
//   absl::StatusOr<nlohmann::json> sweep = RunSessionSweep(options, world, {1, 2, 5, 10, 20});
//   // DIR/sweep.json, DIR/sweep.png; each run in DIR/sweep/N/

#pragma once

#include <vector>

#include <nlohmann/json.hpp>

#include "absl/status/statusor.h"
#include "clients/vehicle_sim/world/world.h"
#include "tools/eval/scenario/scenario.h"

namespace semedge::eval {

// Runs `options` once per count (as options.record.sessions; out_dir/sweep/N for each run)
// and returns one entry per count: sessions, gps_bound_m, absolute and relative mean error
// and F1 at 0.2 m, merged keyframe ATE. Writes out_dir/sweep.json and out_dir/sweep.png.
absl::StatusOr<nlohmann::json> RunSessionSweep(const ScenarioOptions& options,
                                               const vehicle_sim::World& world,
                                               const std::vector<int>& session_counts);

}  // namespace semedge::eval
