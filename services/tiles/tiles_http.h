#pragma once

#include <memory>
#include <string>
#include <thread>

#include "absl/status/statusor.h"
#include "services/tiles/tiles_core.h"
#include "spdlog/logger.h"

namespace httplib {
class Server;
}

namespace semedge::tiles {

// The HTTP adapter of TilesCore (cpp-httplib), for MapLibre, QGIS, GDAL and browsers:
//
//   GET /tiles/{z}/{x}/{y}.mvt     Mapbox Vector Tile, a layer per class (also /{z}/{x}/{y})
//   GET /tiles.json                TileJSON 3.0.0 with vector_layers
//   GET /edges.geojson?bbox=lon0,lat0,lon1,lat1 | polygon=WKT [&class=a,b]
//       [&min_confidence=c] [&limit=n] [&page_token=t]     GeoJSON with 3D coordinates
//   GET /health, /metrics (Prometheus text), / (a Leaflet viewer), /leaflet/* (its files)
//
// Tiles and GeoJSON carry a strong ETag (If-None-Match -> 304), are gzipped when
// Accept-Encoding allows, and every answer carries CORS headers. Bad input is a 400 whose
// JSON body names the field.
//
//   auto server = TilesHttpServer::Start(options, &core, logger);
//   ... (*server)->port() ...
//   (*server)->Shutdown();
class TilesHttpServer {
 public:
  struct Options {
    // Interface and port; port 0 picks a free port.
    std::string host = "0.0.0.0";
    int port = 8080;
    // Worker threads of the server.
    int threads = 16;
    // Requests one keep-alive connection may carry before the server closes it (a map client
    // fetches tens of tiles per view; a reconnect costs a handshake and a thread hand-off).
    int keep_alive_max_requests = 1000;
    // Debian's libjs-leaflet files, served under /leaflet/ for the viewer.
    std::string leaflet_dir = "/usr/share/javascript/leaflet";
    // Value of Access-Control-Allow-Origin.
    std::string cors_origin = "*";
    // Largest GeoJSON answer without a page_token, features.
    int max_geojson_features = 10000;
  };

  static absl::StatusOr<std::unique_ptr<TilesHttpServer>> Start(const Options& options,
                                                                TilesCore* core,
                                                                std::shared_ptr<spdlog::logger> logger);
  ~TilesHttpServer();

  int port() const { return port_; }
  void Shutdown();

 private:
  TilesHttpServer() = default;
  void Route();

  Options options_;
  TilesCore* core_ = nullptr;
  std::shared_ptr<spdlog::logger> logger_;
  std::unique_ptr<httplib::Server> server_;
  std::thread thread_;
  int port_ = 0;
};

// The viewer page served at "/".
const std::string& ViewerPage();

}  // namespace semedge::tiles
