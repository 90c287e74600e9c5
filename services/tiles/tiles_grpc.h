#pragma once

#include <chrono>
#include <condition_variable>
#include <memory>
#include <mutex>
#include <string>
#include <thread>

#include <grpcpp/grpcpp.h>

#include "absl/status/statusor.h"
#include "semedge/v1/map.grpc.pb.h"
#include "services/tiles/tiles_core.h"
#include "spdlog/logger.h"

namespace semedge::tiles {

// The gRPC adapter of TilesCore: semedge.v1.MapService.
class MapServiceImpl final : public v1::MapService::Service {
 public:
  MapServiceImpl(TilesCore* core, std::shared_ptr<spdlog::logger> logger);

  grpc::Status GetTile(grpc::ServerContext* context,
                       const v1::GetTileRequest* request,
                       v1::GetTileResponse* response) override;
  grpc::Status GetEdges(grpc::ServerContext* context,
                        const v1::GetEdgesRequest* request,
                        grpc::ServerWriter<v1::GetEdgesResponse>* writer) override;

 private:
  grpc::Status Edges(grpc::ServerContext* context,
                     const v1::GetEdgesRequest& request,
                     grpc::ServerWriter<v1::GetEdgesResponse>* writer);

  TilesCore* core_;
  std::shared_ptr<spdlog::logger> logger_;
};

// The tile server's gRPC side: MapService plus grpc.health.v1 and reflection. Health
// follows the database (NOT_SERVING while it cannot be reached).
//
//   auto server = TilesGrpcServer::Start(options, &core, logger);
//   ... (*server)->port() ...
//   (*server)->Shutdown();
class TilesGrpcServer {
 public:
  struct Options {
    // host:port to listen on; port 0 picks a free port.
    std::string listen_address = "0.0.0.0:50052";
    // Longest wait for in-flight calls at shutdown.
    std::chrono::milliseconds shutdown_grace{10000};
    // How often the database's reachability is checked for the health status.
    std::chrono::milliseconds health_check_interval{2000};
    // Largest response message, bytes (a tile of 3D edges can be big).
    int max_send_message_bytes = 64 << 20;
  };

  static absl::StatusOr<std::unique_ptr<TilesGrpcServer>> Start(const Options& options,
                                                                TilesCore* core,
                                                                std::shared_ptr<spdlog::logger> logger);
  ~TilesGrpcServer();

  int port() const { return port_; }
  void Shutdown();

 private:
  TilesGrpcServer() = default;
  void WatchDatabase();

  Options options_;
  TilesCore* core_ = nullptr;
  std::shared_ptr<spdlog::logger> logger_;
  std::unique_ptr<MapServiceImpl> service_;
  std::unique_ptr<grpc::Server> server_;
  int port_ = 0;
  std::mutex mutex_;
  std::condition_variable stop_;
  bool stopping_ = false;
  std::thread watcher_;
};

// The proto enum of a class name ("lane_marking" -> SEMANTIC_CLASS_LANE_MARKING); UNSPECIFIED
// for names the contract does not know.
v1::SemanticClass ClassToProto(const std::string& name);
// The inverse; empty for UNSPECIFIED and unknown values.
std::string ClassFromProto(int value);

}  // namespace semedge::tiles
