#include "services/ingest/ingest_service.h"

#include <grpcpp/ext/proto_server_reflection_plugin.h>
#include <grpcpp/health_check_service_interface.h>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "semedge/v1/metadata.h"

namespace semedge::ingest {
namespace {

constexpr char kServiceName[] = "semedge.v1.IngestService";

// Holds one of the in-flight slots for the duration of an upload.
class InFlightSlot {
 public:
  InFlightSlot(std::atomic<int>* counter, int limit) : counter_(counter) {
    acquired_ = counter_->fetch_add(1) < limit;
  }
  ~InFlightSlot() { counter_->fetch_sub(1); }
  bool acquired() const { return acquired_; }

 private:
  std::atomic<int>* counter_;
  bool acquired_;
};

absl::StatusOr<std::string> BearerToken(const grpc::ServerContext& context) {
  const auto& metadata = context.client_metadata();
  const auto it = metadata.find("authorization");
  if (it == metadata.end()) {
    return absl::UnauthenticatedError("authorization: missing (send 'Bearer <token>')");
  }
  const std::string value(it->second.data(), it->second.size());
  if (!absl::StartsWith(value, "Bearer ")) {
    return absl::UnauthenticatedError("authorization: not a bearer token");
  }
  return value.substr(7);
}

}  // namespace

grpc::Status ToGrpcStatus(const absl::Status& status) {
  if (status.ok()) return grpc::Status::OK;
  return grpc::Status(static_cast<grpc::StatusCode>(status.code()), std::string(status.message()));
}

IngestServiceImpl::IngestServiceImpl(Options options,
                                     IngestCore* core,
                                     const auth::TokenAuthority* authority,
                                     std::shared_ptr<spdlog::logger> logger)
    : options_(options),
      core_(core),
      authority_(authority),
      logger_(std::move(logger)),
      rate_limiter_(options.rate_limit) {}

grpc::Status IngestServiceImpl::UploadSubmap(grpc::ServerContext* context,
                                             grpc::ServerReader<v1::UploadSubmapRequest>* reader,
                                             v1::UploadSubmapResponse* response) {
  const auto start = std::chrono::steady_clock::now();
  UploadMeta meta;
  const grpc::Status status = Upload(context, reader, response, &meta);
  const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  if (status.ok()) {
    logger_->debug("upload_ok submap_id={} vehicle_id={} duplicate={} ms={:.1f}", meta.submap_id, meta.vehicle_id,
                   response->duplicate(), ms);
  } else {
    logger_->warn("upload_rejected submap_id={} vehicle_id={} peer={} code={} ms={:.1f} error=\"{}\"", meta.submap_id,
                  meta.vehicle_id, context->peer(), static_cast<int>(status.error_code()), ms,
                  status.error_message());
  }
  return status;
}

grpc::Status IngestServiceImpl::Upload(grpc::ServerContext* context,
                                       grpc::ServerReader<v1::UploadSubmapRequest>* reader,
                                       v1::UploadSubmapResponse* response,
                                       UploadMeta* meta) {
  absl::StatusOr<std::string> token = BearerToken(*context);
  if (!token.ok()) return ToGrpcStatus(token.status());
  absl::StatusOr<std::string> caller = authority_->Verify(*token);
  if (!caller.ok()) return ToGrpcStatus(caller.status());

  if (const std::chrono::milliseconds wait = rate_limiter_.TryAcquire(*caller); wait.count() > 0) {
    context->AddTrailingMetadata(v1::kRetryAfterMsMetadata, std::to_string(wait.count()));
    return grpc::Status(grpc::StatusCode::RESOURCE_EXHAUSTED,
                        absl::StrCat("vehicle_id: '", *caller, "' is over its rate of ", options_.rate_limit.rate_per_s,
                                     " uploads/s; retry in ", wait.count(), " ms"));
  }

  InFlightSlot slot(&in_flight_, options_.max_concurrent_uploads);
  if (!slot.acquired()) {
    return grpc::Status(grpc::StatusCode::RESOURCE_EXHAUSTED,
                        absl::StrCat("uploads: ", options_.max_concurrent_uploads, " in flight; retry with backoff"));
  }

  v1::UploadSubmapRequest request;
  if (!reader->Read(&request) || !request.has_header()) {
    if (context->IsCancelled()) return grpc::Status(grpc::StatusCode::CANCELLED, "upload cancelled by the client");
    return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, "header: the first message must carry the upload header");
  }
  meta->submap_id = request.header().submap_id();
  meta->vehicle_id = request.header().vehicle_id();
  meta->content_sha256 = request.header().content_sha256();
  meta->total_bytes = request.header().total_bytes();
  if (absl::Status checked = core_->CheckMeta(*meta); !checked.ok()) return ToGrpcStatus(checked);
  if (meta->vehicle_id != *caller) {
    return grpc::Status(grpc::StatusCode::PERMISSION_DENIED,
                        absl::StrCat("header.vehicle_id: '", meta->vehicle_id, "' is not the token's vehicle"));
  }

  std::string blob;
  blob.reserve(meta->total_bytes);
  while (reader->Read(&request)) {
    if (request.has_header()) {
      return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, "header: sent twice");
    }
    const std::string& chunk = request.chunk();
    if (chunk.size() > options_.max_chunk_bytes) {
      return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                          absl::StrCat("chunk: ", chunk.size(), " bytes, at most ", options_.max_chunk_bytes));
    }
    if (blob.size() + chunk.size() > meta->total_bytes) {
      return grpc::Status(grpc::StatusCode::DATA_LOSS,
                          absl::StrCat("header.total_bytes: more than the announced ", meta->total_bytes, " bytes sent"));
    }
    blob += chunk;
  }
  if (context->IsCancelled()) {
    return grpc::Status(grpc::StatusCode::CANCELLED, "upload cancelled by the client");
  }
  if (blob.size() < meta->total_bytes) {
    return grpc::Status(grpc::StatusCode::DATA_LOSS,
                        absl::StrCat("header.total_bytes: stream ended after ", blob.size(), " of ",
                                     meta->total_bytes, " bytes"));
  }

  absl::StatusOr<IngestOutcome> outcome = core_->Ingest(*meta, blob, context->deadline());
  if (!outcome.ok()) return ToGrpcStatus(outcome.status());
  response->set_submap_id(outcome->submap_id);
  response->set_duplicate(outcome->duplicate);
  response->set_stored_bytes(outcome->stored_bytes);
  for (const geo::TileKey& tile : outcome->tiles) {
    v1::TileKey* key = response->add_tiles();
    key->set_z(static_cast<uint32_t>(tile.z));
    key->set_x(static_cast<uint32_t>(tile.x));
    key->set_y(static_cast<uint32_t>(tile.y));
  }
  return grpc::Status::OK;
}

absl::StatusOr<std::unique_ptr<IngestServer>> IngestServer::Start(const Options& options,
                                                                  IngestCore* core,
                                                                  db::ConnectionPool* pool,
                                                                  const auth::TokenAuthority* authority,
                                                                  std::shared_ptr<spdlog::logger> logger) {
  std::unique_ptr<IngestServer> server(new IngestServer());
  server->options_ = options;
  server->pool_ = pool;
  server->logger_ = logger;
  server->service_ = std::make_unique<IngestServiceImpl>(options.service, core, authority, logger);

  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  grpc::ServerBuilder builder;
  builder.AddListeningPort(options.listen_address,
                           options.credentials ? options.credentials : grpc::InsecureServerCredentials(),
                           &server->port_);
  builder.RegisterService(server->service_.get());
  // Room for the in-flight uploads plus rejections and health checks.
  grpc::ResourceQuota quota("ingest");
  quota.SetMaxThreads(options.service.max_concurrent_uploads * 2 + 16);
  builder.SetResourceQuota(quota);
  builder.SetMaxReceiveMessageSize(static_cast<int>(options.service.max_chunk_bytes + (64 << 10)));
  server->server_ = builder.BuildAndStart();
  if (server->server_ == nullptr || server->port_ == 0) {
    return absl::UnavailableError(absl::StrCat("cannot listen on ", options.listen_address));
  }
  server->server_->GetHealthCheckService()->SetServingStatus(kServiceName, true);
  server->server_->GetHealthCheckService()->SetServingStatus(true);
  server->watcher_ = std::thread([s = server.get()] { s->WatchDatabase(); });
  logger->info("ingest_listening address={} port={}", options.listen_address, server->port_);
  return server;
}

void IngestServer::WatchDatabase() {
  bool serving = true;
  std::unique_lock<std::mutex> lock(mutex_);
  while (!stop_.wait_for(lock, options_.health_check_interval, [this] { return stopping_; })) {
    lock.unlock();
    bool reachable = false;
    if (absl::StatusOr<db::ConnectionPool::Lease> conn = pool_->Acquire(std::chrono::seconds(2)); conn.ok()) {
      reachable = (*conn)->Exec("SELECT 1").ok();
    } else {
      // All connections busy means the database answers.
      reachable = conn.status().code() == absl::StatusCode::kResourceExhausted;
    }
    lock.lock();
    if (stopping_) break;
    if (reachable != serving) {
      serving = reachable;
      server_->GetHealthCheckService()->SetServingStatus(serving);
      logger_->warn("database_{} serving={}", serving ? "reachable" : "unreachable", serving);
    }
  }
}

void IngestServer::Shutdown() {
  if (server_ == nullptr) return;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (stopping_) return;
    stopping_ = true;
    server_->GetHealthCheckService()->SetServingStatus(false);
  }
  stop_.notify_all();
  if (watcher_.joinable()) watcher_.join();
  logger_->info("ingest_draining in_flight={}", service_->in_flight());
  server_->Shutdown(std::chrono::system_clock::now() + options_.shutdown_grace);
  server_->Wait();
  logger_->info("ingest_stopped");
}

IngestServer::~IngestServer() { Shutdown(); }

}  // namespace semedge::ingest
