#include "common/submap/semantic_class.h"

namespace semedge::submap {

std::string_view SemanticClassName(v1::SemanticClass semantic_class) {
  switch (semantic_class) {
    case v1::SEMANTIC_CLASS_LANE_MARKING:
      return "lane_marking";
    case v1::SEMANTIC_CLASS_DRIVABLE_AREA:
      return "drivable_area";
    case v1::SEMANTIC_CLASS_CROSSWALK:
      return "crosswalk";
    case v1::SEMANTIC_CLASS_STOP_LINE:
      return "stop_line";
    case v1::SEMANTIC_CLASS_ARROW:
      return "arrow";
    default:
      return "unspecified";
  }
}

std::optional<v1::SemanticClass> ParseSemanticClassName(std::string_view name) {
  for (const v1::SemanticClass semantic_class : NamedSemanticClasses()) {
    if (SemanticClassName(semantic_class) == name) return semantic_class;
  }
  return std::nullopt;
}

const std::vector<v1::SemanticClass>& NamedSemanticClasses() {
  static const std::vector<v1::SemanticClass> kClasses = {
      v1::SEMANTIC_CLASS_LANE_MARKING, v1::SEMANTIC_CLASS_DRIVABLE_AREA, v1::SEMANTIC_CLASS_CROSSWALK,
      v1::SEMANTIC_CLASS_STOP_LINE, v1::SEMANTIC_CLASS_ARROW};
  return kClasses;
}

}  // namespace semedge::submap
