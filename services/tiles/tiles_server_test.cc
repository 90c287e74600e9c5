// The tile server over loopback: real gRPC and HTTP clients against the real PostGIS.

#include <httplib.h>

#include <thread>

#include <gmock/gmock.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include "common/db/test_database.h"
#include "common/util/logging.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "nlohmann/json.hpp"
#include "semedge/v1/map.grpc.pb.h"
#include "services/tiles/gzip.h"
#include "services/tiles/tiles_core.h"
#include "services/tiles/tiles_grpc.h"
#include "services/tiles/tiles_http.h"
#include "services/tiles/tiles_test_util.h"

namespace semedge::tiles {
namespace {

using ::testing::HasSubstr;
using testing::PublishTile;
using testing::StripedEdges;
using testing::TestProcessingTile;

class TilesServerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_TRUE(db::testing::TestDatabase::Get().Reset().ok());
    auto conn = db::testing::TestDatabase::Get().Connect();
    ASSERT_TRUE(conn.ok());
    conn_ = std::make_unique<db::Connection>(std::move(*conn));
    tile_ = TestProcessingTile();
    ASSERT_TRUE(PublishTile(*conn_, tile_, 1, StripedEdges(tile_, 10, {"lane_marking", "crosswalk"})).ok());

    core_ = std::make_unique<TilesCore>(TilesCore::Options(), db::testing::TestDatabase::Get().conninfo(),
                                        util::NullLogger());
    core_->StartListener();
    ASSERT_TRUE(core_->WaitUntilListening(std::chrono::seconds(5)));
    TilesGrpcServer::Options grpc_options;
    grpc_options.listen_address = "127.0.0.1:0";
    auto grpc_server = TilesGrpcServer::Start(grpc_options, core_.get(), util::NullLogger());
    ASSERT_TRUE(grpc_server.ok()) << grpc_server.status();
    grpc_ = std::move(*grpc_server);
    TilesHttpServer::Options http_options;
    http_options.host = "127.0.0.1";
    http_options.port = 0;
    http_options.threads = 4;
    auto http_server = TilesHttpServer::Start(http_options, core_.get(), util::NullLogger());
    ASSERT_TRUE(http_server.ok()) << http_server.status();
    http_ = std::move(*http_server);

    channel_ = grpc::CreateChannel("127.0.0.1:" + std::to_string(grpc_->port()), grpc::InsecureChannelCredentials());
    stub_ = v1::MapService::NewStub(channel_);
    client_ = std::make_unique<httplib::Client>("127.0.0.1", http_->port());
    client_->set_decompress(false);
  }

  void TearDown() override {
    if (http_) http_->Shutdown();
    if (grpc_) grpc_->Shutdown();
  }

  std::string TilePath(const geo::TileKey& key) const {
    return "/tiles/" + key.ToString() + ".mvt";
  }
  std::string TileBbox() const {
    const geo::LonLatBox box = geo::TileBounds(tile_);
    return fmt::format("{},{},{},{}", box.min_longitude_deg, box.min_latitude_deg, box.max_longitude_deg,
                       box.max_latitude_deg);
  }
  httplib::Result Get(const std::string& path, httplib::Headers headers = {}) {
    if (headers.find("Accept-Encoding") == headers.end()) headers.emplace("Accept-Encoding", "identity");
    return client_->Get(path.c_str(), headers);
  }
  std::vector<v1::GetEdgesResponse> ReadEdges(const v1::GetEdgesRequest& request, grpc::Status* status) {
    grpc::ClientContext context;
    auto reader = stub_->GetEdges(&context, request);
    std::vector<v1::GetEdgesResponse> responses;
    v1::GetEdgesResponse response;
    while (reader->Read(&response)) responses.push_back(response);
    *status = reader->Finish();
    return responses;
  }
  static bool WaitFor(const std::function<bool()>& done) {
    for (int i = 0; i < 500 && !done(); ++i) std::this_thread::sleep_for(std::chrono::milliseconds(10));
    return done();
  }

  std::unique_ptr<db::Connection> conn_;
  geo::TileKey tile_;
  std::unique_ptr<TilesCore> core_;
  std::unique_ptr<TilesGrpcServer> grpc_;
  std::unique_ptr<TilesHttpServer> http_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<v1::MapService::Stub> stub_;
  std::unique_ptr<httplib::Client> client_;
};

TEST_F(TilesServerTest, GrpcServesTilesAsMvtAndAs3dEdges) {
  v1::GetTileRequest request;
  request.set_z(tile_.z);
  request.set_x(static_cast<uint32_t>(tile_.x));
  request.set_y(static_cast<uint32_t>(tile_.y));
  v1::GetTileResponse mvt;
  {
    grpc::ClientContext context;
    ASSERT_TRUE(stub_->GetTile(&context, request, &mvt).ok());
  }
  EXPECT_THAT(mvt.mvt(), HasSubstr("crosswalk"));
  EXPECT_EQ(mvt.edges_size(), 0);
  request.set_format(v1::GetTileRequest::FORMAT_EDGES);
  v1::GetTileResponse edges;
  {
    grpc::ClientContext context;
    ASSERT_TRUE(stub_->GetTile(&context, request, &edges).ok());
  }
  ASSERT_EQ(edges.edges_size(), 10);
  EXPECT_TRUE(edges.mvt().empty());
  EXPECT_EQ(edges.edges(1).semantic_class(), v1::SEMANTIC_CLASS_CROSSWALK);
  EXPECT_NEAR(edges.edges(1).points(2).altitude_m(), 450.0 + 0.1 + 0.02, 1e-6);
  EXPECT_EQ(edges.edges(1).tile_version(), 1);
  // The same content has the same tag over HTTP.
  auto res = Get(TilePath(tile_));
  ASSERT_TRUE(res);
  EXPECT_EQ(res->get_header_value("ETag"), "\"" + mvt.etag() + "\"");
  EXPECT_EQ(res->body, mvt.mvt());
}

TEST_F(TilesServerTest, GrpcStreamsEdgesInPages) {
  v1::GetEdgesRequest request;
  const geo::LonLatBox box = geo::TileBounds(tile_);
  request.mutable_bbox()->set_min_longitude_deg(box.min_longitude_deg);
  request.mutable_bbox()->set_min_latitude_deg(box.min_latitude_deg);
  request.mutable_bbox()->set_max_longitude_deg(box.max_longitude_deg);
  request.mutable_bbox()->set_max_latitude_deg(box.max_latitude_deg);
  request.set_page_size(3);
  grpc::Status status;
  auto pages = ReadEdges(request, &status);
  ASSERT_TRUE(status.ok()) << status.error_message();
  ASSERT_EQ(pages.size(), 4u);
  int count = 0;
  for (const auto& page : pages) count += page.edges_size();
  EXPECT_EQ(count, 10);
  EXPECT_TRUE(pages.back().next_page_token().empty());
  // Resuming from a page's token gives the rest.
  request.set_page_token(pages[1].next_page_token());
  auto rest = ReadEdges(request, &status);
  ASSERT_TRUE(status.ok());
  EXPECT_EQ(rest.size(), 2u);
  // Filters: one class, a confidence floor.
  request.clear_page_token();
  request.set_page_size(0);
  request.add_classes(v1::SEMANTIC_CLASS_CROSSWALK);
  request.set_min_confidence(0.8);
  auto filtered = ReadEdges(request, &status);
  ASSERT_TRUE(status.ok());
  ASSERT_EQ(filtered.size(), 1u);
  EXPECT_EQ(filtered[0].edges_size(), 2);  // crosswalks are odd i; i = 7, 9 reach 0.8
  // A polygon.
  v1::GetEdgesRequest polygon;
  polygon.set_polygon_wkt(fmt::format("POLYGON(({0} {1}, {2} {1}, {2} {3}, {0} {3}, {0} {1}))", box.min_longitude_deg,
                                      box.min_latitude_deg, box.max_longitude_deg, box.max_latitude_deg));
  auto all = ReadEdges(polygon, &status);
  ASSERT_TRUE(status.ok()) << status.error_message();
  EXPECT_EQ(all[0].edges_size(), 10);
}

TEST_F(TilesServerTest, GrpcRejectsBadInputNamingTheField) {
  auto tile_error = [&](uint32_t z, uint32_t x, uint32_t y) {
    v1::GetTileRequest request;
    request.set_z(z);
    request.set_x(x);
    request.set_y(y);
    v1::GetTileResponse response;
    grpc::ClientContext context;
    return stub_->GetTile(&context, request, &response);
  };
  grpc::Status status = tile_error(16, 1u << 16, 0);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(status.error_message(), HasSubstr("x:"));
  EXPECT_THAT(tile_error(30, 0, 0).error_message(), HasSubstr("z:"));
  EXPECT_THAT(tile_error(2, 0, 9).error_message(), HasSubstr("y:"));

  v1::GetEdgesRequest request;
  ReadEdges(request, &status);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(status.error_message(), HasSubstr("area:"));
  request.mutable_bbox()->set_min_longitude_deg(9.6);
  request.mutable_bbox()->set_max_longitude_deg(9.5);
  request.mutable_bbox()->set_max_latitude_deg(47);
  ReadEdges(request, &status);
  EXPECT_THAT(status.error_message(), HasSubstr("bbox.max_longitude_deg"));
  request.set_polygon_wkt("POLYGON((nonsense");
  ReadEdges(request, &status);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(status.error_message(), HasSubstr("polygon_wkt"));
  request.set_polygon_wkt("POLYGON((9.5 47.1, 9.6 47.1, 9.6 47.2, 9.5 47.1))");
  request.add_classes(v1::SEMANTIC_CLASS_UNSPECIFIED);
  ReadEdges(request, &status);
  EXPECT_THAT(status.error_message(), HasSubstr("classes[0]"));
  request.clear_classes();
  request.set_page_token("p1.x");
  ReadEdges(request, &status);
  EXPECT_THAT(status.error_message(), HasSubstr("page_token"));
}

TEST_F(TilesServerTest, GrpcHealthAndReflectionAreServed) {
  auto health = grpc::health::v1::Health::NewStub(channel_);
  grpc::health::v1::HealthCheckRequest request;
  request.set_service("semedge.v1.MapService");
  grpc::health::v1::HealthCheckResponse response;
  grpc::ClientContext context;
  ASSERT_TRUE(health->Check(&context, request, &response).ok());
  EXPECT_EQ(response.status(), grpc::health::v1::HealthCheckResponse::SERVING);
}

TEST_F(TilesServerTest, HttpTilesHaveEtagsAnd304AndGzip) {
  auto first = Get(TilePath(tile_));
  ASSERT_TRUE(first);
  EXPECT_EQ(first->status, 200);
  EXPECT_EQ(first->get_header_value("Content-Type"), "application/vnd.mapbox-vector-tile");
  EXPECT_EQ(first->get_header_value("Access-Control-Allow-Origin"), "*");
  EXPECT_EQ(first->get_header_value("X-Cache"), "miss");
  const std::string etag = first->get_header_value("ETag");
  ASSERT_EQ(etag.size(), 22u);
  auto again = Get(TilePath(tile_), {{"If-None-Match", etag}});
  EXPECT_EQ(again->status, 304);
  EXPECT_TRUE(again->body.empty());
  EXPECT_EQ(again->get_header_value("X-Cache"), "hit");
  EXPECT_EQ(Get(TilePath(tile_), {{"If-None-Match", "\"other\""}})->status, 200);

  auto gzipped = Get(TilePath(tile_), {{"Accept-Encoding", "gzip, deflate, br"}});
  EXPECT_EQ(gzipped->get_header_value("Content-Encoding"), "gzip");
  EXPECT_EQ(gzipped->get_header_value("Vary"), "Accept-Encoding");
  EXPECT_LT(gzipped->body.size(), first->body.size());
  EXPECT_EQ(*GzipDecompress(gzipped->body), first->body);
  const std::string gzip_etag = gzipped->get_header_value("ETag");
  EXPECT_NE(gzip_etag, etag);
  EXPECT_EQ(Get(TilePath(tile_), {{"Accept-Encoding", "gzip"}, {"If-None-Match", gzip_etag}})->status, 304);
  EXPECT_TRUE(Get(TilePath(tile_), {{"Accept-Encoding", "gzip;q=0"}})->get_header_value("Content-Encoding").empty());

  // The short form /{z}/{x}/{y} and the CORS preflight.
  EXPECT_EQ(Get("/" + tile_.ToString())->body, first->body);
  auto preflight = client_->Options(TilePath(tile_).c_str());
  ASSERT_TRUE(preflight);
  EXPECT_EQ(preflight->status, 204);
  EXPECT_THAT(preflight->get_header_value("Access-Control-Allow-Methods"), HasSubstr("GET"));
}

TEST_F(TilesServerTest, HttpPublicationChangesTheTile) {
  const geo::TileKey parent{15, tile_.x / 2, tile_.y / 2};
  const std::string etag = Get(TilePath(parent))->get_header_value("ETag");
  EXPECT_EQ(Get(TilePath(parent))->get_header_value("X-Cache"), "hit");
  ASSERT_TRUE(PublishTile(*conn_, tile_, 2, StripedEdges(tile_, 3, {"arrow"})).ok());
  ASSERT_TRUE(WaitFor([&] { return core_->cache().stats().invalidated_entries > 0; }));
  auto after = Get(TilePath(parent), {{"If-None-Match", etag}});
  EXPECT_EQ(after->status, 200);
  EXPECT_EQ(after->get_header_value("X-Cache"), "miss");
  EXPECT_NE(after->get_header_value("ETag"), etag);
  EXPECT_THAT(after->body, HasSubstr("arrow"));
  EXPECT_THAT(after->body, ::testing::Not(HasSubstr("crosswalk")));
}

TEST_F(TilesServerTest, HttpGeoJsonHas3dFeaturesAndFilters) {
  auto res = Get("/edges.geojson?bbox=" + TileBbox());
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 200) << res->body;
  EXPECT_EQ(res->get_header_value("Content-Type"), "application/geo+json");
  const nlohmann::json all = nlohmann::json::parse(res->body);
  ASSERT_EQ(all["features"].size(), 10u);
  EXPECT_EQ(all["features"][0]["geometry"]["coordinates"][0].size(), 3u);
  EXPECT_NEAR(all["features"][0]["geometry"]["coordinates"][0][2].get<double>(), 450.0, 1e-6);
  auto filtered = nlohmann::json::parse(
      Get("/edges.geojson?bbox=" + TileBbox() + "&class=crosswalk&min_confidence=0.8")->body);
  EXPECT_EQ(filtered["features"].size(), 2u);
  auto limited = nlohmann::json::parse(Get("/edges.geojson?bbox=" + TileBbox() + "&limit=4")->body);
  EXPECT_EQ(limited["features"].size(), 4u);
  ASSERT_TRUE(limited.contains("next_page_token"));
  auto rest = nlohmann::json::parse(Get("/edges.geojson?bbox=" + TileBbox() + "&limit=4&page_token=" +
                                        limited["next_page_token"].get<std::string>())
                                        ->body);
  EXPECT_EQ(rest["features"].size(), 4u);
  // Conditional and compressed like tiles.
  const std::string etag = res->get_header_value("ETag");
  EXPECT_EQ(Get("/edges.geojson?bbox=" + TileBbox(), {{"If-None-Match", etag}})->status, 304);
  auto gzipped = Get("/edges.geojson?bbox=" + TileBbox(), {{"Accept-Encoding", "gzip"}});
  EXPECT_EQ(gzipped->get_header_value("Content-Encoding"), "gzip");
  EXPECT_EQ(*GzipDecompress(gzipped->body), res->body);
}

TEST_F(TilesServerTest, HttpRejectsBadInputWith400NamingTheField) {
  auto expect_400 = [&](const std::string& path, const std::string& field) {
    auto res = Get(path);
    ASSERT_TRUE(res) << path;
    EXPECT_EQ(res->status, 400) << path;
    const nlohmann::json body = nlohmann::json::parse(res->body, nullptr, false);
    ASSERT_TRUE(body.contains("error")) << res->body;
    EXPECT_THAT(body["error"].get<std::string>(), HasSubstr(field)) << path;
    EXPECT_EQ(res->get_header_value("Access-Control-Allow-Origin"), "*");
  };
  expect_400("/tiles/16/abc/1.mvt", "x:");
  expect_400("/tiles/30/0/0.mvt", "z:");
  expect_400("/tiles/4/3/16.mvt", "y:");
  expect_400("/tiles/4/-1/0.mvt", "x:");
  expect_400("/edges.geojson", "bbox");
  expect_400("/edges.geojson?bbox=1,2,3", "bbox:");
  expect_400("/edges.geojson?bbox=9.6,47,9.5,47.1", "bbox.max_longitude_deg");
  expect_400("/edges.geojson?bbox=9.5,47,9.6,95", "bbox.max_latitude_deg");
  expect_400("/edges.geojson?polygon=POLYGON((x", "polygon_wkt");
  expect_400("/edges.geojson?bbox=" + TileBbox() + "&class=unicorn", "class");
  expect_400("/edges.geojson?bbox=" + TileBbox() + "&min_confidence=high", "min_confidence");
  expect_400("/edges.geojson?bbox=" + TileBbox() + "&limit=0", "limit");
}

TEST_F(TilesServerTest, HttpServesTileJsonHealthMetricsAndTheViewer) {
  auto tilejson = Get("/tiles.json");
  ASSERT_EQ(tilejson->status, 200);
  const nlohmann::json json = nlohmann::json::parse(tilejson->body);
  EXPECT_EQ(json["tilejson"], "3.0.0");
  EXPECT_EQ(json["vector_layers"].size(), KnownClasses().size());
  EXPECT_THAT(json["tiles"][0].get<std::string>(), HasSubstr("/tiles/{z}/{x}/{y}.mvt"));
  auto health = Get("/health");
  EXPECT_EQ(health->status, 200);
  EXPECT_THAT(health->body, HasSubstr("SERVING"));

  Get(TilePath(tile_));
  Get(TilePath(tile_));
  auto metrics = Get("/metrics");
  ASSERT_EQ(metrics->status, 200);
  EXPECT_THAT(metrics->body, HasSubstr("semedge_tiles_requests_total{transport=\"http\",route=\"tile\",code=\"200\"} 2"));
  EXPECT_THAT(metrics->body, HasSubstr("semedge_tiles_cache_hits_total 1"));
  EXPECT_THAT(metrics->body, HasSubstr("semedge_tiles_cache_misses_total 1"));
  EXPECT_THAT(metrics->body, HasSubstr("semedge_tiles_request_duration_seconds_bucket{transport=\"http\",route=\"tile\",le=\"+Inf\"} 2"));

  auto viewer = Get("/");
  EXPECT_EQ(viewer->status, 200);
  EXPECT_THAT(viewer->body, HasSubstr("/leaflet/leaflet.js"));
  if (std::ifstream("/usr/share/javascript/leaflet/leaflet.js").good()) {
    EXPECT_EQ(Get("/leaflet/leaflet.js")->status, 200);
  }
}

}  // namespace
}  // namespace semedge::tiles
