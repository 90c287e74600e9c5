#include "services/merge/descriptor_matcher.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>

namespace semedge::merge {

namespace {

#if defined(__x86_64__)
// The compiler builds the function twice, with the POPCNT instruction (every x86-64 processor
// since 2008-2011) and without (where __builtin_popcountll is a library call, several times
// slower), and the loader picks the one the processor runs.
#define SEMEDGE_POPCNT_CLONES __attribute__((target_clones("popcnt", "default")))
#else
#define SEMEDGE_POPCNT_CLONES
#endif

// The distance of two descriptors, word by word; inlined into each build of FillDistances
// below, so that __builtin_popcountll becomes the instruction where that build may use it.
__attribute__((always_inline)) inline int DistanceOfWords(const submap::Descriptor& a, const submap::Descriptor& b,
                                                          int words) {
  int distance = 0;
  for (int word = 0; word < words; ++word) {
    uint64_t wa = 0;
    uint64_t wb = 0;
    std::memcpy(&wa, a.data() + 8 * word, 8);
    std::memcpy(&wb, b.data() + 8 * word, 8);
    distance += __builtin_popcountll(wa ^ wb);
  }
  return distance;
}

// The distance matrix, row q holding query q's distances to every reference descriptor.
SEMEDGE_POPCNT_CLONES void FillDistances(const std::vector<const submap::Descriptor*>& query,
                                         const std::vector<const submap::Descriptor*>& reference, int words,
                                         int* distances) {
  for (const submap::Descriptor* q : query) {
    for (const submap::Descriptor* r : reference) *distances++ = DistanceOfWords(*q, *r, words);
  }
}

// 64-bit words in the first `bits` of a descriptor.
int WordsOf(int bits) { return std::clamp(bits, 0, submap::kDescriptorBits) / 64; }

}  // namespace

int HammingDistance(const submap::Descriptor& a, const submap::Descriptor& b, int bits) {
  return DistanceOfWords(a, b, WordsOf(bits));
}

int DescriptorMatcher::Options::MaxDistanceBits(int bits) const {
  return static_cast<int>(std::lround(max_distance_bits * static_cast<double>(bits) / submap::kDescriptorBits));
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
    const Options& options, int bits) {
  std::vector<DescriptorMatch> matches;
  if (query.empty() || reference.empty()) return matches;
  const int num_query = static_cast<int>(query.size());
  const int num_reference = static_cast<int>(reference.size());
  std::vector<int> distances(static_cast<size_t>(num_query) * num_reference);
  FillDistances(query, reference, WordsOf(bits), distances.data());
  const int max_distance_bits = options.MaxDistanceBits(bits);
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
    if (best_reference < 0 || best > max_distance_bits) continue;
    if (second != std::numeric_limits<int>::max() && !(best < options.max_ratio * second)) continue;
    if (options.mutual_check && nearest_query[best_reference] != q) continue;
    matches.push_back({q, best_reference, best});
  }
  return matches;
}

}  // namespace semedge::merge
