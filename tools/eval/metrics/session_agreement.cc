#include "tools/eval/metrics/session_agreement.h"

#include <cmath>
#include <map>
#include <unordered_map>
#include <utility>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "tools/eval/metrics/cell_key_hash.h"

namespace semedge::eval {

absl::StatusOr<SessionAgreement> InterSessionAgreement(const std::vector<Eigen::Vector2d>& reference,
                                                       const std::vector<Eigen::Vector2d>& estimate,
                                                       const std::vector<int>& session,
                                                       const SessionAgreementOptions& options) {
  if (!(options.radius_m > 0.0 && std::isfinite(options.radius_m))) {
    return absl::InvalidArgumentError(absl::StrCat("radius_m: ", options.radius_m, " must be positive and finite"));
  }
  if (estimate.size() != reference.size() || session.size() != reference.size()) {
    return absl::InvalidArgumentError(absl::StrCat(reference.size(), " reference positions, ", estimate.size(),
                                                   " estimated and ", session.size(), " sessions: need as many"));
  }
  for (size_t i = 0; i < reference.size(); ++i) {
    for (const auto& [name, points] : {std::pair{"reference", &reference}, std::pair{"estimate", &estimate}}) {
      const Eigen::Vector2d& p = (*points)[i];
      if (!p.allFinite()) {
        return absl::InvalidArgumentError(absl::StrCat(name, "[", i, "]: (", p.x(), ", ", p.y(), ") is not finite"));
      }
    }
  }

  // Keyframes by grid cell of the radius' size: the neighbours lie in the 3 x 3 cells around.
  const double cell_m = options.radius_m;
  const auto cell_of = [cell_m](const Eigen::Vector2d& p) {
    return std::pair<int64_t, int64_t>(static_cast<int64_t>(std::floor(p.x() / cell_m)),
                                       static_cast<int64_t>(std::floor(p.y() / cell_m)));
  };
  std::unordered_map<uint64_t, std::vector<int>, CellKeyHash> cells;
  for (size_t i = 0; i < reference.size(); ++i) {
    const auto [ix, iy] = cell_of(reference[i]);
    cells[CellKey(ix, iy)].push_back(static_cast<int>(i));
  }

  SessionAgreement result;
  std::map<int, std::pair<double, int>> nearest;  // session -> (distance, keyframe)
  for (size_t i = 0; i < reference.size(); ++i) {
    nearest.clear();
    const auto [ix, iy] = cell_of(reference[i]);
    for (int64_t dx = -1; dx <= 1; ++dx) {
      for (int64_t dy = -1; dy <= 1; ++dy) {
        const auto it = cells.find(CellKey(ix + dx, iy + dy));
        if (it == cells.end()) continue;
        for (int j : it->second) {
          if (session[j] == session[i]) continue;
          const double distance = (reference[j] - reference[i]).norm();
          if (distance > options.radius_m) continue;
          auto [entry, inserted] = nearest.emplace(session[j], std::pair(distance, j));
          // Ties go to the earlier keyframe, so that the result does not depend on the grid.
          if (!inserted && std::pair(distance, j) < entry->second) entry->second = {distance, j};
        }
      }
    }
    if (!nearest.empty()) ++result.num_keyframes_paired;
    for (const auto& [other_session, entry] : nearest) {
      const int j = entry.second;
      result.errors_m.push_back(((estimate[i] - estimate[j]) - (reference[i] - reference[j])).norm());
    }
  }
  return result;
}

}  // namespace semedge::eval
