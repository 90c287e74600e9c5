// libFuzzer target: what the ingest runs on the raw bytes of an upload
// (IngestCore::Ingest in services/ingest/ingest_core.cc): DecodeCompressed, Validate, and
// for an accepted submap the geometry it stores (track, touched tiles, length). Any error
// status is a correct answer; a crash, leak, timeout or sanitizer report is a bug.
//
// The first byte of an input chooses the decoder, so that one corpus covers both:
//   even: the rest is an uploaded blob (zstd frame of the wire message), as the ingest sees it;
//   odd:  the rest is the serialized semedge.v1.Submap itself, parsed and converted by
//         FromProto as DecodeCompressed does after zstd. Mutations then reach the converter
//         and the validation without having to keep a zstd frame intact.
// semedge-fuzz-seeds (seeds_main.cc) writes seeds in this format; scripts/fuzz.sh runs both.

#include <cstddef>
#include <cstdint>
#include <string_view>

#include <google/protobuf/arena.h>
#include <google/protobuf/stubs/logging.h>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/geo/tile_math.h"
#include "common/submap/codec.h"
#include "common/submap/submap_geometry.h"
#include "common/submap/validate.h"
#include "semedge/v1/submap.pb.h"

namespace {

namespace submap = semedge::submap;

// DecodeCompressed without the zstd step.
absl::StatusOr<submap::Submap> DecodeWireMessage(std::string_view raw) {
  google::protobuf::Arena arena;
  auto* message = google::protobuf::Arena::CreateMessage<semedge::v1::Submap>(&arena);
  if (!message->ParseFromArray(raw.data(), static_cast<int>(raw.size()))) {
    return absl::InvalidArgumentError("blob: not a serialized semedge.v1.Submap");
  }
  return submap::FromProto(*message);
}

}  // namespace

// Protobuf logs an error for every string field with invalid UTF-8 that it refuses; at
// thousands of inputs a second that only floods the log (fatal messages still abort).
extern "C" int LLVMFuzzerInitialize(int* /*argc*/, char*** /*argv*/) {
  google::protobuf::SetLogHandler(nullptr);
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size == 0) return 0;
  const std::string_view bytes(reinterpret_cast<const char*>(data) + 1, size - 1);
  // The ingest's own options are the defaults (its main.cc sets only max_upload_bytes, far
  // above libFuzzer's -max_len), so the defaults are what an upload meets.
  const absl::StatusOr<submap::Submap> decoded = data[0] % 2 == 0
                                                     ? submap::DecodeCompressed(bytes, submap::CodecOptions())
                                                     : DecodeWireMessage(bytes);
  if (!decoded.ok()) return 0;
  if (!submap::Validate(*decoded, submap::ValidationLimits()).ok()) return 0;
  // Derived from every accepted submap before it is stored, with the ingest's default radius
  // and zoom.
  submap::KeyframeTrack(*decoded);
  submap::TilesTouched(*decoded, semedge::geo::kProcessingZoom, submap::kFootprintRadiusM);
  submap::TrackLengthMeters(*decoded);
  return 0;
}
