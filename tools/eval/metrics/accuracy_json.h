#pragma once

#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "tools/eval/metrics/edge_accuracy.h"

namespace semedge::eval {

// The accuracy block of an evaluation report:
//
//   {"all": {"precision": {"0.05": .., "0.1": .., "0.2": .., "0.5": ..},
//            "recall": {...}, "f1": {...},
//            "mean_m": .., "median_m": .., "p95_m": .., "mean_vertical_m": ..,
//            "gt_length_m": .., "rec_length_m": ..},
//    "lane_marking": {...}, ...}
//
// Threshold keys are the thresholds printed with %g. Undefined values (NaN: no samples, no
// matches) are null.
nlohmann::json ClassAccuracyToJson(const ClassAccuracy& accuracy,
                                   const std::vector<double>& thresholds_m);
nlohmann::json AccuracyToJson(const EdgeAccuracy& accuracy);

// The key of a threshold: "0.05", "0.1", ...
std::string ThresholdKey(double threshold_m);

}  // namespace semedge::eval
