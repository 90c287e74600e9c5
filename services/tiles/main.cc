// semedge-tiles: the read path. Serves the published map as vector tiles, TileJSON and
// GeoJSON over HTTP and as MapService over gRPC, from PostGIS, with a tile cache that
// publications (NOTIFY semedge_publish) invalidate.
//
//   semedge-tiles --db_url postgresql://... --grpc_address 0.0.0.0:50052 --http_address 0.0.0.0:8080
//
// Flags fall back to environment variables: SEMEDGE_DB_URL, SEMEDGE_TILES_GRPC_ADDRESS,
// SEMEDGE_TILES_HTTP_ADDRESS, SEMEDGE_LOG_LEVEL.

#include <signal.h>

#include <cstdlib>
#include <thread>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/flags/usage.h"
#include "absl/strings/numbers.h"
#include "common/db/connection.h"
#include "common/db/migrations.h"
#include "common/util/env.h"
#include "common/util/logging.h"
#include "services/tiles/tiles_core.h"
#include "services/tiles/tiles_grpc.h"
#include "services/tiles/tiles_http.h"

ABSL_FLAG(std::string, db_url, "", "PostgreSQL connection string or URL");
ABSL_FLAG(std::string, grpc_address, "", "host:port of the gRPC server (default 0.0.0.0:50052; empty env: off)");
ABSL_FLAG(std::string, http_address, "", "host:port of the HTTP server (default 0.0.0.0:8080)");
ABSL_FLAG(int, cache_mib, 256, "tile cache size, MiB (0: no cache)");
ABSL_FLAG(int, db_connections, 16, "size of the database connection pool");
ABSL_FLAG(int, statement_timeout_ms, 5000, "time limit of one database statement, ms");
ABSL_FLAG(int, max_features_per_tile, 10000, "most features in one tile (the most confident are kept)");
ABSL_FLAG(int, min_zoom, 12, "smallest zoom announced in TileJSON");
ABSL_FLAG(int, max_zoom, 22, "largest zoom announced in TileJSON");
ABSL_FLAG(int, http_threads, 16, "HTTP worker threads");
ABSL_FLAG(std::string, leaflet_dir, "/usr/share/javascript/leaflet", "Leaflet files for the viewer at /");
ABSL_FLAG(std::string, cors_origin, "*", "Access-Control-Allow-Origin of HTTP answers");
ABSL_FLAG(int, db_wait_s, 120, "how long to wait for the database at start-up, seconds");
ABSL_FLAG(std::string, log_level, "", "trace, debug, info, warn or error (default info)");

namespace {

using semedge::util::FlagOrEnv;

bool SplitHostPort(const std::string& address, std::string* host, int* port) {
  const size_t colon = address.rfind(':');
  if (colon == std::string::npos) return false;
  *host = address.substr(0, colon);
  if (host->size() >= 2 && host->front() == '[' && host->back() == ']') *host = host->substr(1, host->size() - 2);
  return absl::SimpleAtoi(address.substr(colon + 1), port) && *port >= 0 && *port < 65536;
}

}  // namespace

int main(int argc, char** argv) {
  absl::SetProgramUsageMessage("semedge-tiles: serves the map as MVT, TileJSON, GeoJSON and gRPC");
  absl::ParseCommandLine(argc, argv);
  auto logger = semedge::util::MakeServiceLogger(
      "tiles", FlagOrEnv(absl::GetFlag(FLAGS_log_level), "SEMEDGE_LOG_LEVEL", "info"));

  const std::string db_url = FlagOrEnv(absl::GetFlag(FLAGS_db_url), "SEMEDGE_DB_URL", "");
  if (db_url.empty()) {
    logger->error("config_error error=\"no database: pass --db_url or set SEMEDGE_DB_URL\"");
    return 2;
  }
  semedge::tiles::TilesCore::Options core_options;
  core_options.cache_bytes = static_cast<int64_t>(absl::GetFlag(FLAGS_cache_mib)) << 20;
  core_options.db_connections = absl::GetFlag(FLAGS_db_connections);
  core_options.statement_timeout_ms = absl::GetFlag(FLAGS_statement_timeout_ms);
  core_options.max_features_per_tile = absl::GetFlag(FLAGS_max_features_per_tile);
  core_options.min_zoom = absl::GetFlag(FLAGS_min_zoom);
  core_options.max_zoom = absl::GetFlag(FLAGS_max_zoom);
  if (absl::Status valid = core_options.Validate(); !valid.ok()) {
    logger->error("config_error error=\"{}\"", valid.message());
    return 2;
  }
  semedge::tiles::TilesHttpServer::Options http_options;
  const std::string http_address =
      FlagOrEnv(absl::GetFlag(FLAGS_http_address), "SEMEDGE_TILES_HTTP_ADDRESS", "0.0.0.0:8080");
  if (!SplitHostPort(http_address, &http_options.host, &http_options.port)) {
    logger->error("config_error error=\"http_address: '{}' is not host:port\"", http_address);
    return 2;
  }
  http_options.threads = absl::GetFlag(FLAGS_http_threads);
  http_options.leaflet_dir = absl::GetFlag(FLAGS_leaflet_dir);
  http_options.cors_origin = absl::GetFlag(FLAGS_cors_origin);
  semedge::tiles::TilesGrpcServer::Options grpc_options;
  grpc_options.listen_address =
      FlagOrEnv(absl::GetFlag(FLAGS_grpc_address), "SEMEDGE_TILES_GRPC_ADDRESS", "0.0.0.0:50052");

  // Block the stop signals in every thread; the main thread waits for them below.
  sigset_t stop_signals;
  sigemptyset(&stop_signals);
  sigaddset(&stop_signals, SIGINT);
  sigaddset(&stop_signals, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &stop_signals, nullptr);

  // Wait for the database (it may start after us); the schema is the writers' migrations.
  if (!semedge::db::AwaitSchemaLogged(db_url, std::chrono::seconds(absl::GetFlag(FLAGS_db_wait_s)), *logger).ok()) {
    return 1;
  }

  semedge::tiles::TilesCore core(core_options, db_url, logger);
  core.StartListener();
  auto grpc_server = semedge::tiles::TilesGrpcServer::Start(grpc_options, &core, logger);
  if (!grpc_server.ok()) {
    logger->error("listen_error error=\"{}\"", grpc_server.status().message());
    return 1;
  }
  auto http_server = semedge::tiles::TilesHttpServer::Start(http_options, &core, logger);
  if (!http_server.ok()) {
    logger->error("listen_error error=\"{}\"", http_server.status().message());
    return 1;
  }
  logger->info("tiles_ready grpc_port={} http_port={} cache_mib={}", (*grpc_server)->port(), (*http_server)->port(),
               absl::GetFlag(FLAGS_cache_mib));

  int signal_number = 0;
  sigwait(&stop_signals, &signal_number);
  logger->info("shutdown_requested signal={}", signal_number);
  (*http_server)->Shutdown();
  (*grpc_server)->Shutdown();
  return 0;
}
