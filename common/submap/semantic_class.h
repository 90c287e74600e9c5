#pragma once

// The names of the semantic classes (semedge.v1.SemanticClass) where text is wanted: the
// edges table, MVT layers, GeoJSON properties, the evaluation. They are the ground truth's
// class names (clients/vehicle_sim/world/world_types.h).

#include <optional>
#include <string_view>
#include <vector>

#include "semedge/v1/submap.pb.h"

namespace semedge::submap {

// "lane_marking", "drivable_area", "crosswalk", "stop_line", "arrow"; "unspecified" for
// SEMANTIC_CLASS_UNSPECIFIED and values outside the enum.
std::string_view SemanticClassName(v1::SemanticClass semantic_class);

// The inverse of SemanticClassName for the five named classes; nullopt otherwise.
std::optional<v1::SemanticClass> ParseSemanticClassName(std::string_view name);

// The five named classes, in enum order.
const std::vector<v1::SemanticClass>& NamedSemanticClasses();

}  // namespace semedge::submap
