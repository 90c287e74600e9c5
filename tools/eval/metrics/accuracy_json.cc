#include "tools/eval/metrics/accuracy_json.h"

#include <cmath>
#include <cstddef>

#include "absl/strings/str_format.h"

namespace semedge::eval {
namespace {

nlohmann::json Number(double value) {
  return std::isfinite(value) ? nlohmann::json(value) : nlohmann::json(nullptr);
}

nlohmann::json ByThreshold(const std::vector<double>& values,
                           const std::vector<double>& thresholds_m) {
  nlohmann::json object = nlohmann::json::object();
  for (size_t k = 0; k < thresholds_m.size() && k < values.size(); ++k) {
    object[ThresholdKey(thresholds_m[k])] = Number(values[k]);
  }
  return object;
}

}  // namespace

std::string ThresholdKey(double threshold_m) { return absl::StrFormat("%g", threshold_m); }

nlohmann::json ClassAccuracyToJson(const ClassAccuracy& accuracy,
                                   const std::vector<double>& thresholds_m) {
  nlohmann::json object = nlohmann::json::object();
  object["precision"] = ByThreshold(accuracy.precision, thresholds_m);
  object["recall"] = ByThreshold(accuracy.recall, thresholds_m);
  object["f1"] = ByThreshold(accuracy.f1, thresholds_m);
  object["mean_m"] = Number(accuracy.mean_m);
  object["median_m"] = Number(accuracy.median_m);
  object["p95_m"] = Number(accuracy.p95_m);
  object["mean_vertical_m"] = Number(accuracy.mean_vertical_m);
  object["gt_length_m"] = Number(accuracy.gt_length_m);
  object["rec_length_m"] = Number(accuracy.rec_length_m);
  return object;
}

nlohmann::json AccuracyToJson(const EdgeAccuracy& accuracy) {
  nlohmann::json object = nlohmann::json::object();
  for (const auto& [name, class_accuracy] : accuracy.classes) {
    object[name] = ClassAccuracyToJson(class_accuracy, accuracy.thresholds_m);
  }
  return object;
}

}  // namespace semedge::eval
