#include "tools/eval/scenario/sweep.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>

#include "absl/strings/str_cat.h"
#include "tools/eval/scenario/plot.h"
#include "tools/eval/scenario/report.h"

namespace semedge::eval {
namespace {

namespace fs = std::filesystem;

double NumberOr(const nlohmann::json& value, double fallback) {
  return value.is_number() ? value.get<double>() : fallback;
}

}  // namespace

absl::StatusOr<nlohmann::json> RunSessionSweep(const ScenarioOptions& options,
                                               const vehicle_sim::World& world,
                                               const std::vector<int>& session_counts) {
  nlohmann::json rows = nlohmann::json::array();
  Curve bound{"GPS-averaging bound", {}, {}, cv::Scalar(120, 120, 120)};
  Curve absolute{"map error, absolute (mean)", {}, {}, cv::Scalar(200, 80, 30)};
  Curve relative{"map error, relative (mean)", {}, {}, cv::Scalar(30, 140, 30)};
  double y_max = 0.1;
  for (const int sessions : session_counts) {
    ScenarioOptions run = options;
    run.record.sessions = sessions;
    run.keep_serving = false;
    run.out_dir = (fs::path(options.out_dir) / "sweep" / absl::StrCat(sessions)).string();
    fs::create_directories(run.out_dir);
    if (options.progress) std::fprintf(stderr, "eval: sweep: %d sessions\n", sessions);
    absl::StatusOr<ScenarioResult> result = RunScenario(run, world);
    if (!result.ok()) return result.status();
    absl::StatusOr<Report> report = WriteReport(run, *result, world);
    if (!report.ok()) return report.status();
    const nlohmann::json& j = report->json;
    const nlohmann::json& abs_all = j["accuracy"]["absolute"].is_object() ? j["accuracy"]["absolute"]["all"]
                                                                           : nlohmann::json();
    const nlohmann::json& rel_all = j["accuracy"]["relative"].is_object() ? j["accuracy"]["relative"]["all"]
                                                                          : nlohmann::json();
    nlohmann::json row = {
        {"sessions", sessions},
        {"gps_bound_m", j["gps_bound_m"]},
        {"absolute_mean_m", abs_all.is_object() ? abs_all["mean_m"] : nlohmann::json()},
        {"absolute_f1_0.2", abs_all.is_object() ? abs_all["f1"]["0.2"] : nlohmann::json()},
        {"relative_mean_m", rel_all.is_object() ? rel_all["mean_m"] : nlohmann::json()},
        {"relative_f1_0.2", rel_all.is_object() ? rel_all["f1"]["0.2"] : nlohmann::json()},
        {"ate_merged_m", j["trajectory"]["ate_merged_m"]},
        {"registration_success", j["trajectory"]["registration_success"]},
        {"keyframes", j["scenario"]["keyframes"]},
    };
    rows.push_back(row);
    const double x = sessions;
    bound.x.push_back(x);
    bound.y.push_back(NumberOr(row["gps_bound_m"], NAN));
    absolute.x.push_back(x);
    absolute.y.push_back(NumberOr(row["absolute_mean_m"], NAN));
    relative.x.push_back(x);
    relative.y.push_back(NumberOr(row["relative_mean_m"], NAN));
    for (const double y : {bound.y.back(), absolute.y.back(), relative.y.back()}) {
      if (std::isfinite(y)) y_max = std::max(y_max, 1.1 * y);
    }
  }
  const fs::path out(options.out_dir);
  {
    std::ofstream file(out / "sweep.json");
    file << rows.dump(2) << "\n";
    if (!file) return absl::InternalError((out / "sweep.json").string() + ": cannot write");
  }
  if (absl::Status s = SaveCurves({bound, absolute, relative}, y_max,
                                  "map accuracy against the number of sessions", "sessions", "mean error, m",
                                  (out / "sweep.png").string());
      !s.ok()) {
    return s;
  }
  return rows;
}

}  // namespace semedge::eval
