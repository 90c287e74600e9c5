#include "services/merge/descriptor_matcher.h"

#include <cstdint>
#include <cstring>
#include <limits>

namespace semedge::merge {

int HammingDistance(const submap::Descriptor& a, const submap::Descriptor& b) {
  int distance = 0;
  for (int word = 0; word < submap::kDescriptorBytes / 8; ++word) {
    uint64_t wa = 0;
    uint64_t wb = 0;
    std::memcpy(&wa, a.data() + 8 * word, 8);
    std::memcpy(&wb, b.data() + 8 * word, 8);
    distance += __builtin_popcountll(wa ^ wb);
  }
  return distance;
}

absl::Status DescriptorMatcher::Options::Validate() const {
  if (max_distance_bits < 0 || max_distance_bits > 8 * submap::kDescriptorBytes) {
    return absl::InvalidArgumentError("max_distance_bits: must lie in [0, 256]");
  }
  if (!(max_ratio > 0.0 && max_ratio <= 1.0)) {
    return absl::InvalidArgumentError("max_ratio: must lie in (0, 1]");
  }
  return absl::OkStatus();
}

std::vector<DescriptorMatch> DescriptorMatcher::Match(
    const std::vector<const submap::Descriptor*>& query,
    const std::vector<const submap::Descriptor*>& reference,
    const Options& options) {
  std::vector<DescriptorMatch> matches;
  if (query.empty() || reference.empty()) return matches;
  const int num_query = static_cast<int>(query.size());
  const int num_reference = static_cast<int>(reference.size());
  std::vector<int> distances(static_cast<size_t>(num_query) * num_reference);
  for (int q = 0; q < num_query; ++q) {
    for (int r = 0; r < num_reference; ++r) {
      distances[static_cast<size_t>(q) * num_reference + r] =
          HammingDistance(*query[q], *reference[r]);
    }
  }
  // Nearest query descriptor of each reference (for the mutual check).
  std::vector<int> nearest_query(num_reference, -1);
  if (options.mutual_check) {
    for (int r = 0; r < num_reference; ++r) {
      int best = std::numeric_limits<int>::max();
      for (int q = 0; q < num_query; ++q) {
        const int d = distances[static_cast<size_t>(q) * num_reference + r];
        if (d < best) {
          best = d;
          nearest_query[r] = q;
        }
      }
    }
  }
  for (int q = 0; q < num_query; ++q) {
    int best = std::numeric_limits<int>::max();
    int second = std::numeric_limits<int>::max();
    int best_reference = -1;
    for (int r = 0; r < num_reference; ++r) {
      const int d = distances[static_cast<size_t>(q) * num_reference + r];
      if (d < best) {
        second = best;
        best = d;
        best_reference = r;
      } else if (d < second) {
        second = d;
      }
    }
    if (best_reference < 0 || best > options.max_distance_bits) continue;
    if (second != std::numeric_limits<int>::max() && !(best < options.max_ratio * second)) continue;
    if (options.mutual_check && nearest_query[best_reference] != q) continue;
    matches.push_back({q, best_reference, best});
  }
  return matches;
}

}  // namespace semedge::merge
