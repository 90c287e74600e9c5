#include "tools/eval/metrics/edge.h"

#include <cmath>
#include <cstddef>

#include "absl/strings/str_cat.h"
#include "absl/strings/string_view.h"

namespace semedge::eval {

absl::Status ValidateEdges(const std::vector<Edge>& edges, std::string_view name_view) {
  // This Abseil build has its own string_view type.
  const absl::string_view name(name_view.data(), name_view.size());
  for (size_t i = 0; i < edges.size(); ++i) {
    const Edge& edge = edges[i];
    if (edge.edge_class.empty()) {
      return absl::InvalidArgumentError(absl::StrCat(name, "[", i, "].edge_class: empty"));
    }
    if (edge.edge_class == kAllClasses) {
      return absl::InvalidArgumentError(
          absl::StrCat(name, "[", i, "].edge_class: \"all\" is reserved"));
    }
    if (edge.sessions < 0) {
      return absl::InvalidArgumentError(absl::StrCat(name, "[", i, "].sessions: negative"));
    }
    for (size_t j = 0; j < edge.points.size(); ++j) {
      const Eigen::Vector3d& point = edge.points[j];
      if (!point.allFinite()) {
        return absl::InvalidArgumentError(
            absl::StrCat(name, "[", i, "].points[", j, "]: not finite"));
      }
      if (point.cwiseAbs().maxCoeff() > kMaxAbsCoordinateM) {
        return absl::InvalidArgumentError(absl::StrCat(
            name, "[", i, "].points[", j, "]: beyond ", kMaxAbsCoordinateM, " m of the origin"));
      }
    }
  }
  return absl::OkStatus();
}

double PolylineLengthM(const Edge& edge) {
  const size_t n = edge.points.size();
  if (n < 2) return 0.0;
  double length_m = 0.0;
  for (size_t i = 0; i + 1 < n; ++i) length_m += (edge.points[i + 1] - edge.points[i]).norm();
  if (edge.closed) length_m += (edge.points.front() - edge.points.back()).norm();
  return length_m;
}

Eigen::Vector2d HorizontalVertexMean(const Edge& edge) {
  Eigen::Vector2d sum = Eigen::Vector2d::Zero();
  for (const Eigen::Vector3d& p : edge.points) sum += p.head<2>();
  return sum / static_cast<double>(edge.points.size());
}

}  // namespace semedge::eval
