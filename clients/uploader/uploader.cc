#include "clients/uploader/uploader.h"

#include <algorithm>
#include <thread>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "common/util/sha256.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "semedge/v1/metadata.h"

namespace semedge::uploader {

bool IsRetryable(grpc::StatusCode code) {
  return code == grpc::StatusCode::UNAVAILABLE || code == grpc::StatusCode::RESOURCE_EXHAUSTED ||
         code == grpc::StatusCode::DEADLINE_EXCEEDED;
}

Uploader::Uploader(std::shared_ptr<grpc::Channel> channel, std::string token, Options options)
    : stub_(v1::IngestService::NewStub(channel)),
      token_(std::move(token)),
      options_(options),
      rng_(options.seed) {}

grpc::Status Uploader::UploadOnce(const std::string& submap_id,
                                  const std::string& vehicle_id,
                                  std::string_view blob,
                                  v1::UploadSubmapResponse* response,
                                  std::chrono::milliseconds* retry_after) {
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + options_.attempt_timeout);
  context.AddMetadata("authorization", "Bearer " + token_);
  std::unique_ptr<grpc::ClientWriter<v1::UploadSubmapRequest>> writer = stub_->UploadSubmap(&context, response);
  v1::UploadSubmapRequest request;
  v1::UploadHeader* header = request.mutable_header();
  header->set_submap_id(submap_id);
  header->set_vehicle_id(vehicle_id);
  header->set_content_sha256(util::Sha256Hex(blob));
  header->set_total_bytes(blob.size());
  bool open = writer->Write(request);
  for (size_t offset = 0; open && offset < blob.size(); offset += options_.chunk_bytes) {
    request.Clear();
    const std::string_view chunk = blob.substr(offset, options_.chunk_bytes);
    request.set_chunk(chunk.data(), chunk.size());
    open = writer->Write(request);
  }
  // A closed stream means the server answered early; Finish brings its status.
  if (open) writer->WritesDone();
  const grpc::Status status = writer->Finish();
  if (retry_after != nullptr) {
    *retry_after = std::chrono::milliseconds(0);
    const auto& trailers = context.GetServerTrailingMetadata();
    if (const auto it = trailers.find(v1::kRetryAfterMsMetadata); it != trailers.end()) {
      int64_t ms = 0;
      if (absl::SimpleAtoi(absl::string_view(it->second.data(), it->second.size()), &ms) && ms > 0) {
        *retry_after = std::chrono::milliseconds(std::min<int64_t>(ms, 600000));
      }
    }
  }
  return status;
}

absl::StatusOr<UploadReceipt> Uploader::Upload(const std::string& submap_id,
                                               const std::string& vehicle_id,
                                               std::string_view blob) {
  UploadReceipt receipt;
  std::chrono::milliseconds backoff = options_.retry.initial_backoff;
  for (receipt.attempts = 1;; ++receipt.attempts) {
    receipt.response.Clear();
    std::chrono::milliseconds retry_after(0);
    const grpc::Status status = UploadOnce(submap_id, vehicle_id, blob, &receipt.response, &retry_after);
    if (status.ok()) return receipt;
    if (!IsRetryable(status.error_code()) || receipt.attempts >= options_.retry.max_attempts) {
      return absl::Status(static_cast<absl::StatusCode>(status.error_code()),
                          absl::StrCat(status.error_message(), " (after ", receipt.attempts, " attempts)"));
    }
    if (status.error_code() == grpc::StatusCode::RESOURCE_EXHAUSTED) ++receipt.resource_exhausted_retries;
    if (status.error_code() == grpc::StatusCode::UNAVAILABLE) ++receipt.unavailable_retries;
    std::uniform_int_distribution<int64_t> jitter(backoff.count() / 2, backoff.count());
    std::this_thread::sleep_for(std::max(retry_after, std::chrono::milliseconds(jitter(rng_))));
    backoff = std::min(options_.retry.max_backoff,
                       std::chrono::milliseconds(static_cast<int64_t>(backoff.count() * options_.retry.multiplier)));
  }
}

absl::Status CheckHealth(const std::shared_ptr<grpc::Channel>& channel,
                         const std::string& service,
                         std::chrono::milliseconds timeout) {
  auto stub = grpc::health::v1::Health::NewStub(channel);
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + timeout);
  grpc::health::v1::HealthCheckRequest request;
  request.set_service(service);
  grpc::health::v1::HealthCheckResponse response;
  const grpc::Status status = stub->Check(&context, request, &response);
  if (!status.ok()) {
    return absl::Status(static_cast<absl::StatusCode>(status.error_code()), status.error_message());
  }
  if (response.status() != grpc::health::v1::HealthCheckResponse::SERVING) {
    return absl::UnavailableError(absl::StrCat("health: ", grpc::health::v1::HealthCheckResponse::ServingStatus_Name(
                                                               response.status())));
  }
  return absl::OkStatus();
}

}  // namespace semedge::uploader
