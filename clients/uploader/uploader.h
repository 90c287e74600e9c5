#pragma once

#include <chrono>
#include <cstdint>
#include <memory>
#include <random>
#include <string>
#include <string_view>

#include <grpcpp/grpcpp.h>

#include "absl/status/statusor.h"
#include "semedge/v1/ingest.grpc.pb.h"

namespace semedge::uploader {

struct RetryPolicy {
  // Attempts in all, the first included.
  int max_attempts = 10;
  // Backoff before the first retry; doubles (times `multiplier`) up to `max_backoff`, with
  // full jitter.
  std::chrono::milliseconds initial_backoff{100};
  std::chrono::milliseconds max_backoff{5000};
  double multiplier = 2.0;
};

struct UploadReceipt {
  v1::UploadSubmapResponse response;
  // Attempts it took (1 without retries), and of the retries those after back-pressure
  // (RESOURCE_EXHAUSTED) and after an unreachable or restarting server (UNAVAILABLE).
  int attempts = 1;
  int resource_exhausted_retries = 0;
  int unavailable_retries = 0;
};

// Uploads compressed submaps to an IngestService: a header, then chunks. Retries
// UNAVAILABLE, RESOURCE_EXHAUSTED and DEADLINE_EXCEEDED with exponential backoff (an upload
// is idempotent on its id and hash, so a retry after a lost acknowledgement is answered as a
// duplicate); a server that names the wait (trailing metadata `retry-after-ms`, sent with a
// per-vehicle rate limit) is waited for at least that long. Other errors are final and
// returned as they came.
//
//   Uploader uploader(grpc::CreateChannel("127.0.0.1:50051", creds), token, Uploader::Options());
//   absl::StatusOr<UploadReceipt> receipt = uploader.Upload(id, vehicle, blob);
class Uploader {
 public:
  struct Options {
    // Bytes per chunk message (the server accepts at most 1 MiB).
    size_t chunk_bytes = 256u << 10;
    // Deadline of one attempt.
    std::chrono::milliseconds attempt_timeout{30000};
    RetryPolicy retry;
    // Seed of the backoff jitter.
    uint64_t seed = 1;
  };

  Uploader(std::shared_ptr<grpc::Channel> channel, std::string token, Options options);

  // One attempt, no retries. `retry_after`, if given, receives the wait the server asked for
  // (zero where it named none).
  grpc::Status UploadOnce(const std::string& submap_id,
                          const std::string& vehicle_id,
                          std::string_view blob,
                          v1::UploadSubmapResponse* response,
                          std::chrono::milliseconds* retry_after = nullptr);

  // With retries; the final gRPC status on failure, as an absl status with the same code.
  absl::StatusOr<UploadReceipt> Upload(const std::string& submap_id,
                                       const std::string& vehicle_id,
                                       std::string_view blob);

 private:
  std::unique_ptr<v1::IngestService::Stub> stub_;
  const std::string token_;
  const Options options_;
  std::mt19937_64 rng_;
};

// True when a gRPC status code is worth retrying.
bool IsRetryable(grpc::StatusCode code);

// Asks grpc.health.v1 at `channel` for `service` ("" for the server); OK when SERVING.
absl::Status CheckHealth(const std::shared_ptr<grpc::Channel>& channel,
                         const std::string& service,
                         std::chrono::milliseconds timeout);

}  // namespace semedge::uploader
