// semedge-upload: uploads submaps to an ingest service, or checks its health.
//
//   semedge-upload --target 127.0.0.1:50051 --vehicle car-1 --token_secret_file F --generate 3
//   semedge-upload --target 127.0.0.1:50051 --vehicle car-1 --token TOKEN a.submap b.submap
//   semedge-upload --health 127.0.0.1:50051
//
// --generate N makes N random (valid, realistic-size) submaps of one session; files are
// compressed submaps as the codec writes them. Exit code 0 when every submap was stored.

#include <fstream>
#include <iostream>
#include <sstream>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/flags/usage.h"
#include "absl/strings/str_cat.h"
#include "clients/uploader/uploader.h"
#include "common/auth/token.h"
#include "common/submap/codec.h"
#include "common/submap/random_submap.h"
#include "common/util/file.h"

ABSL_FLAG(std::string, target, "127.0.0.1:50051", "ingest service host:port");
ABSL_FLAG(std::string, health, "", "only check the health of this host:port and exit");
ABSL_FLAG(std::string, vehicle, "vehicle-1", "vehicle id to upload as");
ABSL_FLAG(std::string, token, "", "the vehicle's bearer token");
ABSL_FLAG(std::string, token_secret_file, "", "issue the token from this secret instead");
ABSL_FLAG(int, generate, 0, "upload this many generated submaps");
ABSL_FLAG(uint64_t, seed, 1, "seed of generated submaps");
ABSL_FLAG(std::string, session, "", "session id of generated submaps (default: <vehicle>-s<seed>)");

int main(int argc, char** argv) {
  absl::SetProgramUsageMessage("semedge-upload: uploads submaps to semedge-ingest");
  std::vector<char*> files = absl::ParseCommandLine(argc, argv);
  files.erase(files.begin());

  if (!absl::GetFlag(FLAGS_health).empty()) {
    auto channel = grpc::CreateChannel(absl::GetFlag(FLAGS_health), grpc::InsecureChannelCredentials());
    const absl::Status status = semedge::uploader::CheckHealth(channel, "", std::chrono::seconds(3));
    std::cout << (status.ok() ? "SERVING" : std::string(status.message())) << "\n";
    return status.ok() ? 0 : 1;
  }

  const std::string vehicle = absl::GetFlag(FLAGS_vehicle);
  std::string token = absl::GetFlag(FLAGS_token);
  if (token.empty() && !absl::GetFlag(FLAGS_token_secret_file).empty()) {
    absl::StatusOr<std::string> secret = semedge::auth::ReadSecretFile(absl::GetFlag(FLAGS_token_secret_file));
    if (!secret.ok()) {
      std::cerr << secret.status().message() << "\n";
      return 2;
    }
    token = semedge::auth::TokenAuthority(*secret).Issue(vehicle);
  }

  std::vector<std::pair<std::string, std::string>> uploads;  // (submap_id, blob)
  for (int i = 0; i < absl::GetFlag(FLAGS_generate); ++i) {
    semedge::submap::RandomSubmapOptions options;
    options.seed = absl::GetFlag(FLAGS_seed) * 1000 + i;
    options.vehicle_id = vehicle;
    options.session_id = absl::GetFlag(FLAGS_session).empty()
                             ? absl::StrCat(vehicle, "-s", absl::GetFlag(FLAGS_seed))
                             : absl::GetFlag(FLAGS_session);
    options.sequence = static_cast<uint32_t>(i);
    const semedge::submap::Submap submap = semedge::submap::RandomSubmap(options);
    absl::StatusOr<std::string> blob = semedge::submap::EncodeCompressed(submap);
    if (!blob.ok()) {
      std::cerr << blob.status().message() << "\n";
      return 2;
    }
    uploads.emplace_back(submap.submap_id, *blob);
  }
  for (const char* path : files) {
    absl::StatusOr<std::string> content = semedge::util::ReadFileToString(path);
    absl::StatusOr<semedge::submap::Submap> submap =
        content.ok() ? semedge::submap::DecodeCompressed(*content) : absl::StatusOr<semedge::submap::Submap>(content.status());
    if (!submap.ok()) {
      // A read error names the file already.
      std::cerr << (content.ok() ? absl::StrCat(path, ": ") : "") << submap.status().message() << "\n";
      return 2;
    }
    uploads.emplace_back(submap->submap_id, *content);
  }
  if (uploads.empty()) {
    std::cerr << "nothing to upload: give files or --generate N\n";
    return 2;
  }

  semedge::uploader::Uploader uploader(
      grpc::CreateChannel(absl::GetFlag(FLAGS_target), grpc::InsecureChannelCredentials()), token,
      semedge::uploader::Uploader::Options());
  int failed = 0;
  for (const auto& [submap_id, blob] : uploads) {
    absl::StatusOr<semedge::uploader::UploadReceipt> receipt = uploader.Upload(submap_id, vehicle, blob);
    if (receipt.ok()) {
      std::cout << submap_id << ": stored " << blob.size() << " bytes"
                << (receipt->response.duplicate() ? " (duplicate)" : "") << ", "
                << receipt->response.tiles_size() << " tiles\n";
    } else {
      ++failed;
      std::cout << submap_id << ": " << absl::StatusCodeToString(receipt.status().code()) << ": "
                << receipt.status().message() << "\n";
    }
  }
  std::cout << uploads.size() - failed << " stored, " << failed << " failed\n";
  return failed == 0 ? 0 : 1;
}
