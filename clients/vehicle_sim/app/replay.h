#pragma once

#include <chrono>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include <grpcpp/grpcpp.h>

#include "absl/status/statusor.h"
#include "clients/uploader/uploader.h"

namespace semedge::vehicle_sim {

// A submap file of a recording and the vehicle that uploads it.
struct RecordedSubmap {
  std::string vehicle_id;
  std::string path;
};

// The submaps of a recording (DIR/submaps/<vehicle>/<file>.submap), sorted by vehicle and
// file name, so that each vehicle uploads its drives in order.
absl::StatusOr<std::vector<RecordedSubmap>> ListRecordedSubmaps(const std::string& dir);

struct ReplaySummary {
  int submaps = 0;
  int uploaded = 0;
  int duplicates = 0;
  int rejected = 0;
  int retries = 0;
  uint64_t bytes = 0;
  double km = 0.0;
  double seconds = 0.0;
  // Rejections by gRPC code name, with the first message of each.
  std::map<std::string, std::pair<int, std::string>> rejections;

  double bytes_per_km() const { return km > 0 ? bytes / km : 0.0; }
  std::string BriefReport() const;
};

// Replays a recording into an ingest service as a fleet: `vehicles` upload at once, each
// with its own token, each its own submaps in order, at most `rate` submaps per second per
// vehicle; UNAVAILABLE and RESOURCE_EXHAUSTED are retried with backoff.
//
//   FleetReplayer::Options options;
//   options.target = "127.0.0.1:50051";
//   options.token_secret = secret;
//   absl::StatusOr<ReplaySummary> summary = FleetReplayer(options).Replay(submaps);
class FleetReplayer {
 public:
  struct Options {
    std::string target = "127.0.0.1:50051";
    // Vehicles uploading at once.
    int vehicles = 4;
    // Most submaps per second per vehicle; 0 means as fast as possible.
    double rate = 0.0;
    // Tokens are issued from this secret (a fleet operator's tool would fetch them).
    std::string token_secret;
    // Transport security; insecure where null.
    std::shared_ptr<grpc::ChannelCredentials> credentials;
    uploader::Uploader::Options upload;
    // Draw a progress bar on stderr (when it is a terminal).
    bool progress = true;
    // Only the vehicles of this shard: of the recording's vehicles in id order, those whose
    // index modulo shard_count is shard_index (several replaying processes share a fleet).
    int shard_index = 0;
    int shard_count = 1;

    absl::Status Validate() const;
  };

  explicit FleetReplayer(Options options) : options_(std::move(options)) {}

  absl::StatusOr<ReplaySummary> Replay(const std::vector<RecordedSubmap>& submaps) const;

 private:
  Options options_;
};

}  // namespace semedge::vehicle_sim
