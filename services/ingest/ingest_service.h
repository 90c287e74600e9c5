#pragma once

#include <atomic>
#include <condition_variable>
#include <mutex>
#include <thread>
#include <chrono>
#include <memory>
#include <string>

#include <grpcpp/grpcpp.h>

#include "absl/status/statusor.h"
#include "common/auth/token.h"
#include "semedge/v1/ingest.grpc.pb.h"
#include "services/ingest/ingest_core.h"
#include "services/ingest/rate_limiter.h"
#include "spdlog/logger.h"

namespace semedge::ingest {

// The gRPC adapter of IngestCore: authentication, the upload stream, the per-vehicle rate and
// in-flight limits and the mapping of absl codes to gRPC codes.
class IngestServiceImpl final : public v1::IngestService::Service {
 public:
  struct Options {
    // Uploads in flight at once; beyond, RESOURCE_EXHAUSTED (clients back off).
    int max_concurrent_uploads = 32;
    // Largest chunk of an upload stream, bytes.
    size_t max_chunk_bytes = 1u << 20;
    // Uploads per vehicle; over it, RESOURCE_EXHAUSTED with the wait in the trailing
    // metadata `retry-after-ms` (off by default).
    VehicleRateLimiter::Options rate_limit;
  };

  IngestServiceImpl(Options options,
                    IngestCore* core,
                    const auth::TokenAuthority* authority,
                    std::shared_ptr<spdlog::logger> logger);

  grpc::Status UploadSubmap(grpc::ServerContext* context,
                            grpc::ServerReader<v1::UploadSubmapRequest>* reader,
                            v1::UploadSubmapResponse* response) override;

  int in_flight() const { return in_flight_.load(); }

 private:
  grpc::Status Upload(grpc::ServerContext* context,
                      grpc::ServerReader<v1::UploadSubmapRequest>* reader,
                      v1::UploadSubmapResponse* response,
                      UploadMeta* meta);

  const Options options_;
  IngestCore* core_;
  const auth::TokenAuthority* authority_;
  std::shared_ptr<spdlog::logger> logger_;
  VehicleRateLimiter rate_limiter_;
  std::atomic<int> in_flight_{0};
};

// The ingest server: the service plus grpc.health.v1 and reflection. Health follows the
// database (NOT_SERVING while it cannot be reached) and goes NOT_SERVING for good on
// Shutdown, which lets in-flight uploads finish.
//
//   auto server = IngestServer::Start(options, &core, &authority, logger);
//   ... (*server)->port() ...
//   (*server)->Shutdown();
class IngestServer {
 public:
  struct Options {
    // host:port to listen on; port 0 picks a free port.
    std::string listen_address = "0.0.0.0:50051";
    IngestServiceImpl::Options service;
    // Longest wait for in-flight uploads at shutdown.
    std::chrono::milliseconds shutdown_grace{30000};
    // How often the database's reachability is checked for the health status.
    std::chrono::milliseconds health_check_interval{2000};
    // Transport security; insecure where null.
    std::shared_ptr<grpc::ServerCredentials> credentials;
  };

  static absl::StatusOr<std::unique_ptr<IngestServer>> Start(const Options& options,
                                                             IngestCore* core,
                                                             db::ConnectionPool* pool,
                                                             const auth::TokenAuthority* authority,
                                                             std::shared_ptr<spdlog::logger> logger);
  ~IngestServer();

  int port() const { return port_; }
  IngestServiceImpl& service() { return *service_; }
  // NOT_SERVING, then waits for in-flight uploads (up to the grace period) and stops.
  void Shutdown();

 private:
  IngestServer() = default;
  void WatchDatabase();

  Options options_;
  db::ConnectionPool* pool_ = nullptr;
  std::shared_ptr<spdlog::logger> logger_;
  std::unique_ptr<IngestServiceImpl> service_;
  std::unique_ptr<grpc::Server> server_;
  int port_ = 0;
  std::mutex mutex_;
  std::condition_variable stop_;
  bool stopping_ = false;
  std::thread watcher_;
};

// gRPC status of an absl status (the codes are the same numbers).
grpc::Status ToGrpcStatus(const absl::Status& status);

}  // namespace semedge::ingest
