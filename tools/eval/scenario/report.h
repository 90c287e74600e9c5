// The evaluation of a scenario run: metrics against the world's ground truth, written as
// DIR/report.json (keys as issue-defined: mode, scenario, accuracy, gps_bound_m, trajectory,
// bandwidth, runtime_s, peak_rss_mib, plus stages), DIR/report.md, PNG pictures and TUM
// trajectories.
//
//   absl::StatusOr<Report> report = WriteReport(scenario_options, result, world);
//   std::cout << report->summary_table;

#pragma once

#include <string>

#include <nlohmann/json.hpp>

#include "absl/status/statusor.h"
#include "tools/eval/scenario/scenario.h"

namespace semedge::eval {

struct Report {
  nlohmann::json json;
  // The summary table printed at the end of a run.
  std::string summary_table;
  // Paths of the pictures written.
  std::vector<std::string> pictures;
};

absl::StatusOr<Report> WriteReport(const ScenarioOptions& options,
                                   const ScenarioResult& result,
                                   const vehicle_sim::World& world);

}  // namespace semedge::eval
