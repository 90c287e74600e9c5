#pragma once

// Brute-force matching of 256-bit binary (ORB-style) descriptors by Hamming distance with
// Lowe's ratio test and a mutual (cross) check: paper III.B's feature matching between a
// query keyframe and the landmarks around the nearest keyframe of another session.
//
//   DescriptorMatcher::Options options;
//   const std::vector<DescriptorMatch> matches =
//       DescriptorMatcher::Match(query_descriptors, reference_descriptors, options);
//   for (const DescriptorMatch& m : matches) use(query[m.query_index],
//   reference[m.reference_index]);

#include <vector>

#include "absl/status/status.h"
#include "common/submap/submap.h"

namespace semedge::merge {

// The distance of the first `bits` of two descriptors (a multiple of 64: the bits that both
// submaps send, submap::Submap::descriptor_bits).
int HammingDistance(const submap::Descriptor& a, const submap::Descriptor& b,
                    int bits = submap::kDescriptorBits);

struct DescriptorMatch {
  int query_index = 0;
  int reference_index = 0;
  // Hamming distance, bits.
  int distance_bits = 0;
};

class DescriptorMatcher {
 public:
  struct Options {
    // Largest accepted distance, bits (of 256; unrelated descriptors differ by about 128).
    // Descriptors compared on fewer bits take it in proportion (MaxDistanceBits).
    int max_distance_bits = 64;
    // The best distance must be below this fraction of the second best (Lowe's ratio test).
    double max_ratio = 0.8;
    // Keep a match only if the query descriptor is also the reference's nearest one.
    bool mutual_check = true;

    absl::Status Validate() const;
    // max_distance_bits for descriptors compared on their first `bits`.
    int MaxDistanceBits(int bits) const;
  };

  // Matches in increasing query index; ties in distance go to the lower index, so the
  // result depends only on the inputs. Descriptors are compared on their first `bits` (a
  // multiple of 64: the fewer that the two submaps send).
  static std::vector<DescriptorMatch> Match(const std::vector<const submap::Descriptor*>& query,
                                            const std::vector<const submap::Descriptor*>& reference,
                                            const Options& options, int bits = submap::kDescriptorBits);
};

}  // namespace semedge::merge
