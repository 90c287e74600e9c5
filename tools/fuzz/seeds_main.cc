// semedge-fuzz-seeds: writes a seed corpus for semedge-fuzz-submap into a directory.
//
//   semedge-fuzz-seeds --out DIR [--count 20]
//
// Each file is one fuzzer input, its first byte choosing the decoder (submap_fuzzer.cc):
// `count` random valid submaps as uploaded blobs (small drives at places spread over the
// globe, so that the inputs stay far below -max_len), a few of them also as bare wire
// messages, and truncations of some of both so that the error paths are covered from the
// start. Deterministic. Exit code 0 when every file was written and every whole seed decodes
// and validates.

#include <cstdint>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <string>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/flags/usage.h"
#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "common/submap/codec.h"
#include "common/submap/random_submap.h"
#include "common/submap/validate.h"

ABSL_FLAG(std::string, out, "", "directory to write the seeds into (created)");
ABSL_FLAG(int, count, 20, "number of random submaps");

namespace {

namespace submap = semedge::submap;

// The first byte of a fuzzer input: even for a blob, odd for a wire message.
constexpr char kBlobInput = 0;
constexpr char kMessageInput = 1;

// Every fourth submap is also written bare and cut.
constexpr int kVariantEvery = 4;

absl::Status WriteInput(const std::filesystem::path& path, char decoder, std::string_view bytes) {
  std::ofstream file(path, std::ios::binary | std::ios::trunc);
  file.put(decoder);
  file.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  if (!file) return absl::InternalError(absl::StrCat(path.string(), ": cannot write"));
  return absl::OkStatus();
}

// A small valid submap; `i` varies its size, place and format version.
submap::Submap SeedSubmap(int i, int count) {
  submap::RandomSubmapOptions options;
  options.seed = static_cast<uint64_t>(i) + 1;
  options.sequence = static_cast<uint32_t>(i);
  const double fraction = static_cast<double>(i) / count;
  options.latitude_deg = -80.0 + 160.0 * fraction;
  options.longitude_deg = -179.9 + 359.8 * static_cast<double>((i * 7) % count) / count;
  options.altitude_m = -100.0 + 50.0 * (i % 10);
  options.length_m = 3.0 + 6.0 * (i % 7);
  options.observations_per_keyframe = 4 + 4 * (i % 4);
  options.contours_per_keyframe = i % 4;
  options.points_per_contour = 3 + 5 * (i % 3);
  submap::Submap submap = submap::RandomSubmap(options);
  // The format versions the decoder reads, in turn, so that all are covered.
  submap.format_version =
      submap::kOldestFormatVersion + i % (submap::kFormatVersion - submap::kOldestFormatVersion + 1);
  return submap;
}

absl::Status WriteSeeds(const std::filesystem::path& dir, int count) {
  std::error_code error;
  std::filesystem::create_directories(dir, error);
  if (error) return absl::InternalError(absl::StrCat(dir.string(), ": ", error.message()));
  for (int i = 0; i < count; ++i) {
    const std::string name = absl::StrCat("seed-", i);
    const submap::Submap submap = SeedSubmap(i, count);
    absl::StatusOr<std::string> blob = submap::EncodeCompressed(submap);
    if (!blob.ok()) return blob.status();
    // A seed that the ingest would reject starts the fuzzer off the path it is meant to cover.
    absl::StatusOr<submap::Submap> decoded = submap::DecodeCompressed(*blob);
    if (!decoded.ok()) return decoded.status();
    if (absl::Status valid = submap::Validate(*decoded); !valid.ok()) return valid;
    if (absl::Status written = WriteInput(dir / (name + "-blob"), kBlobInput, *blob); !written.ok()) return written;
    if (i % kVariantEvery != 0) continue;

    absl::StatusOr<semedge::v1::Submap> message = submap::ToProto(submap);
    if (!message.ok()) return message.status();
    const std::string raw = message->SerializeAsString();
    const std::string_view blob_view(*blob);
    const std::string_view raw_view(raw);
    for (const absl::Status& written : {
             WriteInput(dir / (name + "-message"), kMessageInput, raw_view),
             WriteInput(dir / (name + "-blob-half"), kBlobInput, blob_view.substr(0, blob_view.size() / 2)),
             WriteInput(dir / (name + "-blob-short"), kBlobInput, blob_view.substr(0, blob_view.size() - 1)),
             WriteInput(dir / (name + "-message-half"), kMessageInput, raw_view.substr(0, raw_view.size() / 2)),
         }) {
      if (!written.ok()) return written;
    }
  }
  return absl::OkStatus();
}

}  // namespace

int main(int argc, char** argv) {
  absl::SetProgramUsageMessage("semedge-fuzz-seeds --out DIR [--count N]: seeds for semedge-fuzz-submap");
  absl::ParseCommandLine(argc, argv);
  const std::string out = absl::GetFlag(FLAGS_out);
  const int count = absl::GetFlag(FLAGS_count);
  if (out.empty() || count < 1) {
    std::cerr << "semedge-fuzz-seeds: need --out DIR and --count >= 1\n";
    return 2;
  }
  if (absl::Status status = WriteSeeds(out, count); !status.ok()) {
    std::cerr << "semedge-fuzz-seeds: " << status << "\n";
    return 1;
  }
  return 0;
}
