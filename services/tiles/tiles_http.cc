#include "services/tiles/tiles_http.h"

#include <httplib.h>

#include <chrono>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "absl/strings/strip.h"
#include "common/util/logging.h"
#include "common/util/sha256.h"
#include "nlohmann/json.hpp"
#include "services/tiles/gzip.h"

namespace semedge::tiles {
namespace {

constexpr char kMvtType[] = "application/vnd.mapbox-vector-tile";
// Not in cpp-httplib's list of compressible types: the gzip decision stays ours.
constexpr char kGeoJsonType[] = "application/geo+json";
constexpr char kJsonType[] = "application/json; charset=utf-8";

int HttpStatus(const absl::Status& status) {
  switch (status.code()) {
    case absl::StatusCode::kInvalidArgument:
      return 400;
    case absl::StatusCode::kNotFound:
      return 404;
    case absl::StatusCode::kAborted:
      return 409;
    case absl::StatusCode::kDeadlineExceeded:
      return 504;
    case absl::StatusCode::kUnavailable:
    case absl::StatusCode::kResourceExhausted:
      return 503;
    default:
      return 500;
  }
}

void SendError(httplib::Response& res, const absl::Status& status) {
  res.status = HttpStatus(status);
  const nlohmann::json body = {{"error", std::string(status.message())},
                               {"code", absl::StatusCodeToString(status.code())}};
  res.set_content(body.dump(), kJsonType);
}

// True when If-None-Match names `etag` (either encoding's tag), or is "*".
bool NotModified(const httplib::Request& req, const std::string& etag) {
  if (!req.has_header("If-None-Match")) return false;
  for (absl::string_view tag : absl::StrSplit(req.get_header_value("If-None-Match"), ',')) {
    tag = absl::StripAsciiWhitespace(tag);
    absl::ConsumePrefix(&tag, "W/");
    if (tag == "*") return true;
    absl::ConsumePrefix(&tag, "\"");
    absl::ConsumeSuffix(&tag, "\"");
    absl::ConsumeSuffix(&tag, "-gz");
    if (tag == etag) return true;
  }
  return false;
}

// A body with its validator: 304 when the client has it, else gzipped where accepted (with
// its own tag, as the bytes differ). `gzipped` may hold the precomputed encoding.
void SendCacheable(const httplib::Request& req,
                   httplib::Response& res,
                   const std::string& body,
                   const std::string* gzipped,
                   const std::string& etag,
                   const char* content_type) {
  const bool gzip = !body.empty() && AcceptsGzip(req.get_header_value("Accept-Encoding"));
  res.set_header("ETag", absl::StrCat("\"", etag, gzip ? "-gz" : "", "\""));
  res.set_header("Vary", "Accept-Encoding");
  res.set_header("Cache-Control", "no-cache");
  if (NotModified(req, etag)) {
    res.status = 304;
    return;
  }
  res.status = 200;
  if (gzip) {
    res.set_header("Content-Encoding", "gzip");
    res.set_content(gzipped != nullptr && !gzipped->empty() ? *gzipped : GzipCompress(body), content_type);
  } else {
    res.set_content(body, content_type);
  }
}

absl::StatusOr<int64_t> ParseCoordinate(const std::string& text, const char* field) {
  int64_t value = 0;
  if (!absl::SimpleAtoi(text, &value)) {
    return absl::InvalidArgumentError(absl::StrCat(field, ": '", text, "' is not an integer"));
  }
  return value;
}

absl::StatusOr<geo::TileKey> ParseTileKey(const httplib::Match& matches) {
  geo::TileKey key;
  absl::StatusOr<int64_t> z = ParseCoordinate(matches[1], "z");
  if (!z.ok()) return z.status();
  absl::StatusOr<int64_t> x = ParseCoordinate(matches[2], "x");
  if (!x.ok()) return x.status();
  absl::StatusOr<int64_t> y = ParseCoordinate(matches[3], "y");
  if (!y.ok()) return y.status();
  if (*z < 0 || *z > geo::kMaxZoom) {
    return absl::InvalidArgumentError(absl::StrCat("z: ", *z, " is outside [0, ", geo::kMaxZoom, "]"));
  }
  key.z = static_cast<int>(*z);
  key.x = *x;
  key.y = *y;
  return key;
}

absl::StatusOr<AreaQuery> ParseAreaQuery(const httplib::Request& req, int max_features) {
  AreaQuery query;
  if (req.has_param("bbox")) {
    absl::StatusOr<geo::LonLatBox> box = ParseBbox(req.get_param_value("bbox"), "bbox");
    if (!box.ok()) return box.status();
    query.bbox = *box;
  } else if (req.has_param("polygon")) {
    query.polygon_wkt = req.get_param_value("polygon");
    if (query.polygon_wkt.empty()) return absl::InvalidArgumentError("polygon: empty");
  } else {
    return absl::InvalidArgumentError("bbox: required (lon0,lat0,lon1,lat1), or polygon=WKT");
  }
  if (req.has_param("class")) {
    for (absl::string_view name : absl::StrSplit(req.get_param_value("class"), ',', absl::SkipEmpty())) {
      query.classes.emplace_back(name);
    }
  }
  if (req.has_param("min_confidence") &&
      !absl::SimpleAtod(req.get_param_value("min_confidence"), &query.min_confidence)) {
    return absl::InvalidArgumentError(
        absl::StrCat("min_confidence: '", req.get_param_value("min_confidence"), "' is not a number"));
  }
  query.page_size = max_features;
  if (req.has_param("limit")) {
    int limit = 0;
    if (!absl::SimpleAtoi(req.get_param_value("limit"), &limit) || limit < 1 || limit > max_features) {
      return absl::InvalidArgumentError(absl::StrCat("limit: must be an integer in [1, ", max_features, "]"));
    }
    query.page_size = limit;
  }
  query.page_token = req.get_param_value("page_token");
  return query;
}

}  // namespace

absl::StatusOr<std::unique_ptr<TilesHttpServer>> TilesHttpServer::Start(const Options& options,
                                                                        TilesCore* core,
                                                                        std::shared_ptr<spdlog::logger> logger) {
  if (options.threads < 1) return absl::InvalidArgumentError("threads: must be >= 1");
  if (options.max_geojson_features < 1 || options.max_geojson_features > core->options().max_page_size) {
    return absl::InvalidArgumentError("max_geojson_features: must be in [1, the core's max_page_size]");
  }
  if (options.keep_alive_max_requests < 1) return absl::InvalidArgumentError("keep_alive_max_requests: must be >= 1");
  std::unique_ptr<TilesHttpServer> server(new TilesHttpServer());
  server->options_ = options;
  server->core_ = core;
  server->logger_ = std::move(logger);
  server->server_ = std::make_unique<httplib::Server>();
  const int threads = options.threads;
  server->server_->new_task_queue = [threads] { return new httplib::ThreadPool(threads); };
  // Small answers: without this, delayed ACKs add tens of ms per keep-alive request.
  server->server_->set_tcp_nodelay(true);
  server->server_->set_keep_alive_max_count(static_cast<size_t>(options.keep_alive_max_requests));
  server->Route();
  if (options.port == 0) {
    server->port_ = server->server_->bind_to_any_port(options.host);
  } else if (server->server_->bind_to_port(options.host, options.port)) {
    server->port_ = options.port;
  }
  if (server->port_ <= 0) {
    return absl::UnavailableError(absl::StrCat("cannot listen on ", options.host, ":", options.port));
  }
  server->thread_ = std::thread([s = server.get()] { s->server_->listen_after_bind(); });
  // stop() before the accept loop runs would be lost: wait for it.
  while (!server->server_->is_running()) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  server->logger_->info("tiles_http_listening host={} port={}", options.host, server->port_);
  return server;
}

void TilesHttpServer::Route() {
  httplib::Server& http = *server_;
  http.set_default_headers({{"Access-Control-Allow-Origin", options_.cors_origin},
                            {"Access-Control-Expose-Headers", "ETag, Content-Encoding"}});
  http.Options(".*", [](const httplib::Request&, httplib::Response& res) {
    res.status = 204;
    res.set_header("Access-Control-Allow-Methods", "GET, HEAD, OPTIONS");
    res.set_header("Access-Control-Allow-Headers", "If-None-Match, Accept-Encoding, Content-Type");
    res.set_header("Access-Control-Max-Age", "86400");
  });

  // Every route counts and times itself.
  auto timed = [this](const char* route, auto handler) {
    return [this, route, handler](const httplib::Request& req, httplib::Response& res) {
      const auto start = std::chrono::steady_clock::now();
      handler(req, res);
      const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
      core_->metrics().RecordRequest("http", route, absl::StrCat(res.status), seconds);
      logger_->debug("http_request route={} path={} status={} ms={:.2f}", route, req.path, res.status, seconds * 1e3);
    };
  };

  auto tile = timed("tile", [this](const httplib::Request& req, httplib::Response& res) {
    absl::StatusOr<geo::TileKey> key = ParseTileKey(req.matches);
    absl::StatusOr<TileResult> result = key.ok() ? core_->GetTile(*key, TileFormat::kMvt) : key.status();
    if (!result.ok()) return SendError(res, result.status());
    res.set_header("X-Cache", result->cache_hit ? "hit" : "miss");
    SendCacheable(req, res, result->content->mvt, &result->content->mvt_gzip, result->content->etag, kMvtType);
  });
  http.Get(R"(/tiles/([^/]+)/([^/]+)/([^/.]+)\.(?:mvt|pbf))", tile);
  http.Get(R"(/(\d+)/(\d+)/(\d+)(?:\.mvt|\.pbf)?)", tile);

  http.Get("/tiles.json", timed("tilejson", [this](const httplib::Request& req, httplib::Response& res) {
             const std::string host = req.has_header("Host") ? req.get_header_value("Host")
                                                             : absl::StrCat("localhost:", port_);
             absl::StatusOr<std::string> json = core_->TileJson(absl::StrCat("http://", host, "/tiles/{z}/{x}/{y}.mvt"));
             if (!json.ok()) return SendError(res, json.status());
             res.set_header("Cache-Control", "no-cache");
             res.set_content(*json, kJsonType);
           }));

  http.Get("/edges.geojson", timed("edges", [this](const httplib::Request& req, httplib::Response& res) {
             absl::StatusOr<AreaQuery> query = ParseAreaQuery(req, options_.max_geojson_features);
             absl::StatusOr<EdgePage> page = query.ok() ? core_->GetEdges(*query) : query.status();
             if (!page.ok()) {
               // The core names its fields as the proto does; the query string says "class".
               if (page.status().code() == absl::StatusCode::kInvalidArgument &&
                   absl::StartsWith(page.status().message(), "classes")) {
                 return SendError(res, absl::InvalidArgumentError(absl::StrCat("class: ", page.status().message())));
               }
               return SendError(res, page.status());
             }
             const std::string body = EdgesToGeoJson(page->edges, page->next_page_token);
             SendCacheable(req, res, body, nullptr, util::Sha256Hex(body).substr(0, 20), kGeoJsonType);
           }));

  http.Get("/health", timed("health", [this](const httplib::Request&, httplib::Response& res) {
             const absl::Status database = core_->CheckDatabase();
             const bool serving = database.ok() || database.code() == absl::StatusCode::kResourceExhausted;
             const nlohmann::json body = {{"status", serving ? "SERVING" : "NOT_SERVING"},
                                          {"database", database.ok() ? "ok" : std::string(database.message())},
                                          {"publish_listener", core_->listening()}};
             res.status = serving ? 200 : 503;
             res.set_header("Cache-Control", "no-store");
             res.set_content(body.dump(), kJsonType);
           }));

  http.Get("/metrics", [this](const httplib::Request&, httplib::Response& res) {
    res.set_header("Cache-Control", "no-store");
    res.set_content(core_->metrics().Render(core_->cache().stats()), "text/plain; version=0.0.4; charset=utf-8");
  });

  http.Get("/", [](const httplib::Request&, httplib::Response& res) {
    res.set_content(ViewerPage(), "text/html; charset=utf-8");
  });
  if (!options_.leaflet_dir.empty() && !http.set_mount_point("/leaflet", options_.leaflet_dir)) {
    logger_->warn("leaflet_missing dir={} viewer=without_map", options_.leaflet_dir);
  }
}

void TilesHttpServer::Shutdown() {
  if (server_ == nullptr) return;
  server_->stop();
  if (thread_.joinable()) thread_.join();
  server_.reset();
  logger_->info("tiles_http_stopped");
}

TilesHttpServer::~TilesHttpServer() { Shutdown(); }

}  // namespace semedge::tiles
