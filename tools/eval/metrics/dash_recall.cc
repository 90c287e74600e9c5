#include "tools/eval/metrics/dash_recall.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <unordered_map>

#include "absl/strings/str_cat.h"
#include "tools/eval/metrics/cell_key_hash.h"

namespace semedge::eval {
namespace {

// Even-odd rule in the horizontal plane; the ring closes by itself.
bool InsideRing(const Eigen::Vector2d& p, const std::vector<Eigen::Vector3d>& ring) {
  bool inside = false;
  for (size_t i = 0, j = ring.size() - 1; i < ring.size(); j = i++) {
    const Eigen::Vector2d a = ring[i].head<2>(), b = ring[j].head<2>();
    if ((a.y() > p.y()) != (b.y() > p.y()) && p.x() < (b.x() - a.x()) * (p.y() - a.y()) / (b.y() - a.y()) + a.x()) {
      inside = !inside;
    }
  }
  return inside;
}

double DistanceToRing(const Eigen::Vector2d& p, const std::vector<Eigen::Vector3d>& ring) {
  double best = std::numeric_limits<double>::infinity();
  for (size_t i = 0, j = ring.size() - 1; i < ring.size(); j = i++) {
    const Eigen::Vector2d a = ring[j].head<2>(), ab = ring[i].head<2>() - a;
    const double length2 = ab.squaredNorm();
    const double t = length2 > 0.0 ? std::clamp((p - a).dot(ab) / length2, 0.0, 1.0) : 0.0;
    best = std::min(best, (a + t * ab - p).norm());
  }
  return best;
}

// The outlines that may hold dashes, found by the grid cells their boxes (grown by the
// tolerance) cover.
class OutlineIndex {
 public:
  // About a dash's length: most outlines fall in a few cells, and a lookup tests few.
  static constexpr double kCellM = 4.0;

  OutlineIndex(const std::vector<Edge>& edges, const DashRecallOptions& options)
      : edges_(edges), tolerance_m_(options.tolerance_m) {
    for (size_t e = 0; e < edges.size(); ++e) {
      const Edge& edge = edges[e];
      if (!edge.closed || edge.points.size() < 3 || edge.edge_class != options.marking_class) continue;
      Eigen::Vector2d lo = edge.points.front().head<2>(), hi = lo;
      for (const Eigen::Vector3d& p : edge.points) {
        lo = lo.cwiseMin(p.head<2>());
        hi = hi.cwiseMax(p.head<2>());
      }
      lo.array() -= tolerance_m_;
      hi.array() += tolerance_m_;
      for (int64_t ix = Cell(lo.x()); ix <= Cell(hi.x()); ++ix) {
        for (int64_t iy = Cell(lo.y()); iy <= Cell(hi.y()); ++iy) cells_[CellKey(ix, iy)].push_back(e);
      }
    }
  }

  // Indices of the outlines holding `centre`.
  std::vector<size_t> Holding(const Eigen::Vector2d& centre) const {
    std::vector<size_t> holding;
    const auto it = cells_.find(CellKey(Cell(centre.x()), Cell(centre.y())));
    if (it == cells_.end()) return holding;
    for (size_t e : it->second) {
      const std::vector<Eigen::Vector3d>& ring = edges_[e].points;
      if (InsideRing(centre, ring) || DistanceToRing(centre, ring) <= tolerance_m_) holding.push_back(e);
    }
    return holding;
  }

 private:
  static int64_t Cell(double coordinate_m) { return static_cast<int64_t>(std::floor(coordinate_m / kCellM)); }

  const std::vector<Edge>& edges_;
  double tolerance_m_;
  std::unordered_map<uint64_t, std::vector<size_t>, CellKeyHash> cells_;
};

}  // namespace

absl::Status DashRecallOptions::Validate() const {
  if (!(tolerance_m >= 0.0 && tolerance_m <= 10.0)) {
    return absl::InvalidArgumentError(absl::StrCat("tolerance_m: ", tolerance_m, ", need [0, 10]"));
  }
  if (marking_class.empty()) return absl::InvalidArgumentError("marking_class: empty");
  return absl::OkStatus();
}

double DashRecall::recall() const {
  return seen > 0 ? static_cast<double>(separate) / seen : std::numeric_limits<double>::quiet_NaN();
}

absl::StatusOr<DashRecall> DashesFound(const std::vector<Edge>& dashes,
                                       const std::vector<Edge>& reconstructed,
                                       const Coverage& coverage,
                                       const DashRecallOptions& options) {
  if (absl::Status status = options.Validate(); !status.ok()) return status;
  if (absl::Status status = ValidateEdges(dashes, "dashes"); !status.ok()) return status;
  if (absl::Status status = ValidateEdges(reconstructed, "reconstructed"); !status.ok()) return status;
  std::vector<Eigen::Vector2d> centres;
  centres.reserve(dashes.size());
  for (size_t d = 0; d < dashes.size(); ++d) {
    if (!dashes[d].closed) return absl::InvalidArgumentError(absl::StrCat("dashes[", d, "]: not closed"));
    if (dashes[d].points.size() < 3) {
      return absl::InvalidArgumentError(
          absl::StrCat("dashes[", d, "].points: ", dashes[d].points.size(), " points, need 3"));
    }
    centres.push_back(HorizontalVertexMean(dashes[d]));
  }

  const OutlineIndex outlines(reconstructed, options);
  // How many dashes each outline holds.
  std::vector<int> dashes_held(reconstructed.size(), 0);
  std::vector<std::vector<size_t>> holders(dashes.size());
  for (size_t d = 0; d < dashes.size(); ++d) {
    holders[d] = outlines.Holding(centres[d]);
    for (size_t e : holders[d]) ++dashes_held[e];
  }

  DashRecall recall;
  for (size_t d = 0; d < dashes.size(); ++d) {
    const std::vector<Eigen::Vector3d>& points = dashes[d].points;
    if (!std::all_of(points.begin(), points.end(),
                     [&](const Eigen::Vector3d& p) { return coverage.Contains(p.head<2>()); })) {
      continue;
    }
    ++recall.seen;
    if (holders[d].empty()) {
      ++recall.missed;
    } else if (std::any_of(holders[d].begin(), holders[d].end(), [&](size_t e) { return dashes_held[e] == 1; })) {
      ++recall.separate;
    } else {
      ++recall.merged;
    }
  }
  return recall;
}

}  // namespace semedge::eval
