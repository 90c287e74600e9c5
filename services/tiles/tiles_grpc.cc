#include "services/tiles/tiles_grpc.h"

#include <grpcpp/ext/proto_server_reflection_plugin.h>
#include <grpcpp/health_check_service_interface.h>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "common/submap/semantic_class.h"
#include "common/util/logging.h"

namespace semedge::tiles {
namespace {

constexpr char kServiceName[] = "semedge.v1.MapService";

grpc::Status ToGrpcStatus(const absl::Status& status) {
  if (status.ok()) return grpc::Status::OK;
  return grpc::Status(static_cast<grpc::StatusCode>(status.code()), std::string(status.message()));
}

std::string CodeName(const grpc::Status& status) {
  return absl::StatusCodeToString(static_cast<absl::StatusCode>(status.error_code()));
}

void ToProto(const Edge& edge, v1::Edge* out) {
  out->set_edge_id(edge.edge_id);
  out->set_semantic_class(ClassToProto(edge.semantic_class));
  out->set_type(edge.type);
  out->set_closed(edge.closed);
  out->mutable_points()->Reserve(static_cast<int>(edge.points.size()));
  for (const Point3& point : edge.points) {
    v1::Point3* p = out->add_points();
    p->set_longitude_deg(point.longitude_deg);
    p->set_latitude_deg(point.latitude_deg);
    p->set_altitude_m(point.altitude_m);
  }
  out->set_observation_count(static_cast<uint32_t>(edge.observation_count));
  out->set_session_count(static_cast<uint32_t>(edge.session_count));
  out->set_residual_px(edge.residual_px);
  out->set_confidence(edge.confidence);
  out->set_tile_version(edge.tile_version);
}

}  // namespace

v1::SemanticClass ClassToProto(const std::string& name) {
  return submap::ParseSemanticClassName(name).value_or(v1::SEMANTIC_CLASS_UNSPECIFIED);
}

std::string ClassFromProto(int value) {
  if (value == v1::SEMANTIC_CLASS_UNSPECIFIED || !v1::SemanticClass_IsValid(value)) return "";
  return std::string(submap::SemanticClassName(static_cast<v1::SemanticClass>(value)));
}

MapServiceImpl::MapServiceImpl(TilesCore* core, std::shared_ptr<spdlog::logger> logger)
    : core_(core), logger_(std::move(logger)) {}

grpc::Status MapServiceImpl::GetTile(grpc::ServerContext* /*context*/,
                                     const v1::GetTileRequest* request,
                                     v1::GetTileResponse* response) {
  const auto start = std::chrono::steady_clock::now();
  const geo::TileKey key{static_cast<int>(request->z()), request->x(), request->y()};
  grpc::Status status;
  bool cache_hit = false;
  if (request->format() != v1::GetTileRequest::FORMAT_UNSPECIFIED &&
      request->format() != v1::GetTileRequest::FORMAT_MVT && request->format() != v1::GetTileRequest::FORMAT_EDGES) {
    status = grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, absl::StrCat("format: unknown value ", request->format()));
  } else {
    const TileFormat format =
        request->format() == v1::GetTileRequest::FORMAT_EDGES ? TileFormat::kEdges : TileFormat::kMvt;
    absl::StatusOr<TileResult> result = core_->GetTile(key, format);
    status = ToGrpcStatus(result.status());
    if (result.ok()) {
      cache_hit = result->cache_hit;
      const TileContent& content = *result->content;
      if (format == TileFormat::kMvt) {
        response->set_mvt(content.mvt);
      } else {
        response->mutable_edges()->Reserve(static_cast<int>(content.edges.size()));
        for (const Edge& edge : content.edges) ToProto(edge, response->add_edges());
      }
      response->set_etag(content.etag);
    }
  }
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  core_->metrics().RecordRequest("grpc", "tile", CodeName(status), seconds);
  logger_->debug("grpc_tile tile={} format={} code={} cache_hit={} ms={:.2f}", key.ToString(),
                 static_cast<int>(request->format()), static_cast<int>(status.error_code()), cache_hit, seconds * 1e3);
  return status;
}

grpc::Status MapServiceImpl::GetEdges(grpc::ServerContext* context,
                                      const v1::GetEdgesRequest* request,
                                      grpc::ServerWriter<v1::GetEdgesResponse>* writer) {
  const auto start = std::chrono::steady_clock::now();
  const grpc::Status status = Edges(context, *request, writer);
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  core_->metrics().RecordRequest("grpc", "edges", CodeName(status), seconds);
  logger_->debug("grpc_edges code={} ms={:.2f} error=\"{}\"", static_cast<int>(status.error_code()), seconds * 1e3,
                 status.error_message());
  return status;
}

grpc::Status MapServiceImpl::Edges(grpc::ServerContext* context,
                                   const v1::GetEdgesRequest& request,
                                   grpc::ServerWriter<v1::GetEdgesResponse>* writer) {
  AreaQuery query;
  switch (request.area_case()) {
    case v1::GetEdgesRequest::kBbox:
      query.bbox = geo::LonLatBox{request.bbox().min_longitude_deg(), request.bbox().min_latitude_deg(),
                                  request.bbox().max_longitude_deg(), request.bbox().max_latitude_deg()};
      break;
    case v1::GetEdgesRequest::kPolygonWkt:
      query.polygon_wkt = request.polygon_wkt();
      if (query.polygon_wkt.empty()) {
        return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, "polygon_wkt: empty");
      }
      break;
    default:
      return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, "area: set bbox or polygon_wkt");
  }
  for (int i = 0; i < request.classes_size(); ++i) {
    const std::string name = ClassFromProto(request.classes(i));
    if (name.empty()) {
      return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                          absl::StrCat("classes[", i, "]: ", request.classes(i), " is not a semantic class"));
    }
    query.classes.push_back(name);
  }
  query.min_confidence = request.min_confidence();
  if (request.page_size() > static_cast<uint32_t>(core_->options().max_page_size)) {
    return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                        absl::StrCat("page_size: ", request.page_size(), " exceeds ", core_->options().max_page_size));
  }
  query.page_size = static_cast<int>(request.page_size());
  query.page_token = request.page_token();
  // The whole area, page after page; each message carries the token to resume from.
  while (true) {
    if (context->IsCancelled()) return grpc::Status(grpc::StatusCode::CANCELLED, "cancelled by the client");
    absl::StatusOr<EdgePage> page = core_->GetEdges(query);
    if (!page.ok()) return ToGrpcStatus(page.status());
    v1::GetEdgesResponse response;
    response.mutable_edges()->Reserve(static_cast<int>(page->edges.size()));
    for (const Edge& edge : page->edges) ToProto(edge, response.add_edges());
    response.set_next_page_token(page->next_page_token);
    if (!writer->Write(response)) return grpc::Status(grpc::StatusCode::CANCELLED, "client went away");
    if (page->next_page_token.empty()) return grpc::Status::OK;
    query.page_token = page->next_page_token;
  }
}

absl::StatusOr<std::unique_ptr<TilesGrpcServer>> TilesGrpcServer::Start(const Options& options,
                                                                        TilesCore* core,
                                                                        std::shared_ptr<spdlog::logger> logger) {
  std::unique_ptr<TilesGrpcServer> server(new TilesGrpcServer());
  server->options_ = options;
  server->core_ = core;
  server->logger_ = logger;
  server->service_ = std::make_unique<MapServiceImpl>(core, logger);

  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  grpc::ServerBuilder builder;
  builder.AddListeningPort(options.listen_address, grpc::InsecureServerCredentials(), &server->port_);
  builder.RegisterService(server->service_.get());
  builder.SetMaxSendMessageSize(options.max_send_message_bytes);
  server->server_ = builder.BuildAndStart();
  if (server->server_ == nullptr || server->port_ == 0) {
    return absl::UnavailableError(absl::StrCat("cannot listen on ", options.listen_address));
  }
  server->server_->GetHealthCheckService()->SetServingStatus(kServiceName, true);
  server->server_->GetHealthCheckService()->SetServingStatus(true);
  server->watcher_ = std::thread([s = server.get()] { s->WatchDatabase(); });
  logger->info("tiles_grpc_listening address={} port={}", options.listen_address, server->port_);
  return server;
}

void TilesGrpcServer::WatchDatabase() {
  bool serving = true;
  std::unique_lock<std::mutex> lock(mutex_);
  while (!stop_.wait_for(lock, options_.health_check_interval, [this] { return stopping_; })) {
    lock.unlock();
    const absl::Status status = core_->CheckDatabase();
    // All connections busy means the database answers.
    const bool reachable = status.ok() || status.code() == absl::StatusCode::kResourceExhausted;
    lock.lock();
    if (stopping_) break;
    if (reachable != serving) {
      serving = reachable;
      server_->GetHealthCheckService()->SetServingStatus(serving);
      server_->GetHealthCheckService()->SetServingStatus(kServiceName, serving);
      logger_->warn("database_{} serving={}", serving ? "reachable" : "unreachable", serving);
    }
  }
}

void TilesGrpcServer::Shutdown() {
  if (server_ == nullptr) return;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (stopping_) return;
    stopping_ = true;
    server_->GetHealthCheckService()->SetServingStatus(false);
  }
  stop_.notify_all();
  if (watcher_.joinable()) watcher_.join();
  server_->Shutdown(std::chrono::system_clock::now() + options_.shutdown_grace);
  server_->Wait();
  logger_->info("tiles_grpc_stopped");
}

TilesGrpcServer::~TilesGrpcServer() { Shutdown(); }

}  // namespace semedge::tiles
