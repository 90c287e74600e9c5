#pragma once

#include <cstddef>
#include <string>
#include <string_view>

#include "absl/status/statusor.h"
#include "common/submap/submap.h"
#include "semedge/v1/submap.pb.h"

namespace semedge::submap {

// The submap codec: quantize and delta-code (ToProto), serialize, zstd-compress; and back.
// Quantization steps are those of proto/semedge/v1/submap.proto: mm for positions,
// microradians for rotations, microseconds for time, 1/4 px for keypoints and 1/2 px for
// contour points (1/8 and 1/4 px before version 4), 1e-7 deg for GPS. Consecutive contour
// points that quantize to the same value are sent once. Submap::format_version picks the
// encoding (4, the default: version 3 on those coarser steps, with the contour points coded
// anew; 3: version 2's keyframes, contours
// and landmarks range-coded, streams.h; 2: keypoints as residuals against their landmark's
// projection; 1: as they are); decoding reads all four.
//
//   absl::StatusOr<std::string> blob = EncodeCompressed(submap);
//   absl::StatusOr<Submap> back = DecodeCompressed(*blob, CodecOptions());

struct CodecOptions {
  // zstd compression level (1 fast .. 19 small).
  int zstd_level = 9;
  // Upper bound of the decompressed size, bytes; protects against decompression bombs.
  size_t max_decompressed_bytes = 32u << 20;
  // Most repeated messages a decode admits, counted on the wire before anything is parsed:
  // a parsed message takes up to ~160 times its wire size (an empty keyframe is 2 bytes on
  // the wire), so a small blob of empty messages would otherwise cost gigabytes. The
  // defaults are ValidationLimits'; WithCountLimits (validate.h) sets them from other limits.
  size_t max_keyframes = 5000;
  size_t max_landmarks = 200000;
  size_t max_contours = 200000;
  // Format version 3's streams can say "a million points" in a few bytes, where a message
  // would take megabytes on the wire; these bound what their decode admits. All contours
  // together: 2^22 points are 32 MiB as repeated fields; all observations, 2^22 of them, 48 MiB.
  size_t max_points_per_contour = 20000;
  size_t max_contour_points = size_t{1} << 22;
  size_t max_observations_per_keyframe = 5000;
  size_t max_observations = size_t{1} << 22;
};

// Quantizes a submap into its wire message. Fails with INVALID_ARGUMENT (naming the field)
// where a value does not fit its quantized range; Validate() first to get all rules checked.
absl::StatusOr<v1::Submap> ToProto(const Submap& submap);

// Decodes a wire message. Fails with INVALID_ARGUMENT and the field path on structural errors
// (a format version it does not read, wrong descriptor length, odd coordinate counts,
// mismatched lists, overflowing sums). Does not check semantic rules: call Validate() on the
// result.
absl::StatusOr<Submap> FromProto(const v1::Submap& message, const CodecOptions& options = CodecOptions());

absl::StatusOr<std::string> EncodeCompressed(const Submap& submap,
                                             const CodecOptions& options = CodecOptions());

// zstd-decompresses and parses the wire message, without converting it.
absl::StatusOr<v1::Submap> DecompressToProto(std::string_view compressed,
                                             const CodecOptions& options = CodecOptions());

absl::StatusOr<Submap> DecodeCompressed(std::string_view compressed,
                                        const CodecOptions& options = CodecOptions());

// zstd helpers.
absl::StatusOr<std::string> Compress(std::string_view raw, int level);
absl::StatusOr<std::string> Decompress(std::string_view compressed, size_t max_bytes);

}  // namespace semedge::submap
