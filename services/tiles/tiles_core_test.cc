#include "services/tiles/tiles_core.h"

#include <atomic>
#include <set>
#include <thread>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "common/db/test_database.h"
#include "common/util/logging.h"
#include "fmt/format.h"
#include "nlohmann/json.hpp"
#include "services/tiles/tiles_test_util.h"

namespace semedge::tiles {
namespace {

using ::testing::HasSubstr;
using testing::PublishTile;
using testing::StripedEdges;
using testing::TestProcessingTile;

class TilesCoreTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_TRUE(db::testing::TestDatabase::Get().Reset().ok());
    auto conn = db::testing::TestDatabase::Get().Connect();
    ASSERT_TRUE(conn.ok()) << conn.status();
    conn_ = std::make_unique<db::Connection>(std::move(*conn));
  }

  std::unique_ptr<TilesCore> MakeCore(TilesCore::Options options = TilesCore::Options()) {
    return std::make_unique<TilesCore>(options, db::testing::TestDatabase::Get().conninfo(), util::NullLogger());
  }

  static AreaQuery TileArea(const geo::TileKey& key) {
    AreaQuery query;
    query.bbox = geo::TileBounds(key);
    return query;
  }

  // Waits until the cache has processed `count` invalidations or clears.
  static bool WaitFor(const std::function<bool()>& done) {
    for (int i = 0; i < 500 && !done(); ++i) std::this_thread::sleep_for(std::chrono::milliseconds(10));
    return done();
  }

  std::unique_ptr<db::Connection> conn_;
};

TEST_F(TilesCoreTest, ServesAnMvtLayerPerClass) {
  const geo::TileKey tile = TestProcessingTile();
  ASSERT_TRUE(PublishTile(*conn_, tile, 1, StripedEdges(tile, 6, {"lane_marking", "drivable_area"})).ok());
  auto core = MakeCore();
  absl::StatusOr<TileResult> result = core->GetTile(tile, TileFormat::kMvt);
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_FALSE(result->cache_hit);
  EXPECT_EQ(result->content->feature_count, 6);
  EXPECT_FALSE(result->content->truncated);
  EXPECT_THAT(result->content->mvt, HasSubstr("lane_marking"));
  EXPECT_THAT(result->content->mvt, HasSubstr("drivable_area"));
  EXPECT_THAT(result->content->mvt, HasSubstr("height_m"));
  EXPECT_FALSE(result->content->mvt_gzip.empty());
  EXPECT_EQ(result->content->etag.size(), 20u);
}

TEST_F(TilesCoreTest, ServesOtherZoomsAndEmptyTiles) {
  const geo::TileKey tile = TestProcessingTile();
  ASSERT_TRUE(PublishTile(*conn_, tile, 1, StripedEdges(tile, 8, {"lane_marking"})).ok());
  auto core = MakeCore();
  // The parent at zoom 12 holds all; a child at 17 holds the lines through its half.
  auto parent = core->GetTile({12, tile.x >> 4, tile.y >> 4}, TileFormat::kMvt);
  ASSERT_TRUE(parent.ok()) << parent.status();
  EXPECT_EQ(parent->content->feature_count, 8);
  auto child = core->GetTile({17, tile.x * 2, tile.y * 2}, TileFormat::kMvt);
  ASSERT_TRUE(child.ok()) << child.status();
  EXPECT_EQ(child->content->feature_count, 4);
  auto far = core->GetTile({16, tile.x + 5, tile.y}, TileFormat::kMvt);
  ASSERT_TRUE(far.ok());
  EXPECT_EQ(far->content->feature_count, 0);
  EXPECT_TRUE(far->content->mvt.empty());
}

TEST_F(TilesCoreTest, CapsFeaturesPerTileKeepingTheMostConfident) {
  const geo::TileKey tile = TestProcessingTile();
  ASSERT_TRUE(PublishTile(*conn_, tile, 1, StripedEdges(tile, 10, {"lane_marking"})).ok());
  TilesCore::Options options;
  options.max_features_per_tile = 4;
  auto core = MakeCore(options);
  auto mvt = core->GetTile(tile, TileFormat::kMvt);
  ASSERT_TRUE(mvt.ok());
  EXPECT_EQ(mvt->content->feature_count, 4);
  EXPECT_TRUE(mvt->content->truncated);
  auto edges = core->GetTile(tile, TileFormat::kEdges);
  ASSERT_TRUE(edges.ok());
  ASSERT_EQ(edges->content->edges.size(), 4u);
  for (const Edge& edge : edges->content->edges) EXPECT_GE(edge.confidence, 0.75);
}

TEST_F(TilesCoreTest, TileWithExactlyTheCapIsWhole) {
  const geo::TileKey tile = TestProcessingTile();
  ASSERT_TRUE(PublishTile(*conn_, tile, 1, StripedEdges(tile, 4, {"lane_marking", "crosswalk"})).ok());
  TilesCore::Options options;
  options.max_features_per_tile = 4;
  auto capped = MakeCore(options)->GetTile(tile, TileFormat::kMvt);
  ASSERT_TRUE(capped.ok()) << capped.status();
  EXPECT_EQ(capped->content->feature_count, 4);
  EXPECT_FALSE(capped->content->truncated);
  // The same tile as a server without a cap in reach makes it.
  auto uncapped = MakeCore()->GetTile(tile, TileFormat::kMvt);
  ASSERT_TRUE(uncapped.ok());
  EXPECT_EQ(capped->content->mvt, uncapped->content->mvt);
}

TEST_F(TilesCoreTest, TileEdgesCarryFull3dCoordinates) {
  const geo::TileKey tile = TestProcessingTile();
  std::vector<testing::TestEdge> edges = StripedEdges(tile, 2, {"stop_line"}, 512.25);
  ASSERT_TRUE(PublishTile(*conn_, tile, 3, edges).ok());
  auto core = MakeCore();
  auto result = core->GetTile(tile, TileFormat::kEdges);
  ASSERT_TRUE(result.ok()) << result.status();
  ASSERT_EQ(result->content->edges.size(), 2u);
  const Edge& edge = result->content->edges[0];
  EXPECT_EQ(edge.semantic_class, "stop_line");
  EXPECT_EQ(edge.tile_version, 3);
  ASSERT_EQ(edge.points.size(), edges[0].points.size());
  EXPECT_NEAR(edge.points[3].altitude_m, edges[0].points[3].altitude_m, 1e-6);
  EXPECT_NEAR(edge.points[3].longitude_deg, edges[0].points[3].longitude_deg, 1e-8);
  EXPECT_NEAR(edge.points[3].latitude_deg, edges[0].points[3].latitude_deg, 1e-8);
}

TEST_F(TilesCoreTest, RejectsBadTileKeysNamingTheCoordinate) {
  auto core = MakeCore();
  auto result = core->GetTile({16, 1 << 16, 0}, TileFormat::kMvt);
  EXPECT_EQ(result.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(result.status().message(), HasSubstr("x:"));
  result = core->GetTile({25, 0, 0}, TileFormat::kMvt);
  EXPECT_THAT(result.status().message(), HasSubstr("z:"));
  result = core->GetTile({3, 0, -1}, TileFormat::kEdges);
  EXPECT_THAT(result.status().message(), HasSubstr("y:"));
}

TEST_F(TilesCoreTest, ServesOnlyThePublishedVersion) {
  const geo::TileKey tile = TestProcessingTile();
  ASSERT_TRUE(PublishTile(*conn_, tile, 1, StripedEdges(tile, 3, {"lane_marking"})).ok());
  // Rows of a version being written (not yet published) stay invisible.
  ASSERT_TRUE(conn_->ExecScript(
                       "INSERT INTO edges (z, x, y, tile_version, semantic_class, edge_type, closed, geom, "
                       "observation_count, session_count, residual_px, confidence, mean_height_m) "
                       "SELECT z, x, y, 2, semantic_class, edge_type, closed, geom, 1, 1, 1, 1, 1 FROM edges")
                  .ok());
  auto core = MakeCore();
  auto page = core->GetEdges(TileArea(tile));
  ASSERT_TRUE(page.ok()) << page.status();
  EXPECT_EQ(page->edges.size(), 3u);
  auto mvt = core->GetTile(tile, TileFormat::kMvt);
  EXPECT_EQ(mvt->content->feature_count, 3);
}

TEST_F(TilesCoreTest, FiltersEdgesByAreaClassAndConfidence) {
  const geo::TileKey tile = TestProcessingTile();
  ASSERT_TRUE(PublishTile(*conn_, tile, 1, StripedEdges(tile, 10, {"lane_marking", "crosswalk"})).ok());
  ASSERT_TRUE(PublishTile(*conn_, TestProcessingTile(1, 0), 1,
                          StripedEdges(TestProcessingTile(1, 0), 4, {"arrow"}))
                  .ok());
  auto core = MakeCore();
  AreaQuery query = TileArea(tile);
  EXPECT_EQ(core->GetEdges(query)->edges.size(), 10u);
  query.classes = {"crosswalk"};
  auto crosswalks = core->GetEdges(query);
  ASSERT_TRUE(crosswalks.ok());
  ASSERT_EQ(crosswalks->edges.size(), 5u);
  for (const Edge& edge : crosswalks->edges) EXPECT_EQ(edge.semantic_class, "crosswalk");
  query.classes = {};
  query.min_confidence = 0.8;
  auto confident = core->GetEdges(query);
  for (const Edge& edge : confident->edges) EXPECT_GE(edge.confidence, 0.8);
  EXPECT_EQ(confident->edges.size(), 4u);  // 0.5 + 0.5 i / 9 >= 0.8 for i = 6..9

  // Both tiles through a polygon spanning them.
  const geo::LonLatBox a = geo::TileBounds(tile);
  const geo::LonLatBox b = geo::TileBounds(TestProcessingTile(1, 0));
  AreaQuery polygon;
  polygon.polygon_wkt = fmt::format("POLYGON(({0} {1}, {2} {1}, {2} {3}, {0} {3}, {0} {1}))", a.min_longitude_deg,
                                    a.min_latitude_deg, b.max_longitude_deg, a.max_latitude_deg);
  auto both = core->GetEdges(polygon);
  ASSERT_TRUE(both.ok()) << both.status();
  EXPECT_EQ(both->edges.size(), 14u);
  // A thin triangle in the first tile's southern half: only the lines crossing it.
  polygon.polygon_wkt = fmt::format("POLYGON(({0} {1}, {2} {1}, {0} {3}, {0} {1}))", a.min_longitude_deg,
                                    a.min_latitude_deg, a.max_longitude_deg,
                                    (a.min_latitude_deg + a.max_latitude_deg) / 2);
  auto half = core->GetEdges(polygon);
  ASSERT_TRUE(half.ok()) << half.status();
  EXPECT_EQ(half->edges.size(), 5u);
}

TEST_F(TilesCoreTest, RejectsBadAreasNamingTheField) {
  auto core = MakeCore();
  AreaQuery query;
  EXPECT_THAT(core->GetEdges(query).status().message(), HasSubstr("area:"));
  query.bbox = geo::LonLatBox{9.5, 47.2, 9.6, 47.1};
  auto status = core->GetEdges(query).status();
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(status.message(), HasSubstr("bbox.max_latitude_deg"));
  query.bbox = geo::LonLatBox{190, 47.0, 191, 47.1};
  EXPECT_THAT(core->GetEdges(query).status().message(), HasSubstr("bbox.min_longitude_deg"));
  query.bbox.reset();
  query.polygon_wkt = "POLYGON((0 0, 1 0, 1";
  status = core->GetEdges(query).status();
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(status.message(), HasSubstr("polygon_wkt: not valid WKT"));
  query.polygon_wkt = "LINESTRING(0 0, 1 1)";
  EXPECT_THAT(core->GetEdges(query).status().message(), HasSubstr("expected POLYGON"));
  query.polygon_wkt = "POLYGON((0 0, 1 1, 1 0, 0 1, 0 0))";
  EXPECT_THAT(core->GetEdges(query).status().message(), HasSubstr("invalid polygon"));
  query.polygon_wkt = "POLYGON((0 0, 1000 0, 1000 1, 0 0))";
  EXPECT_THAT(core->GetEdges(query).status().message(), HasSubstr("WGS84"));
  query = TileArea(TestProcessingTile());
  query.classes = {"lane_marking", "unicorn"};
  EXPECT_THAT(core->GetEdges(query).status().message(), HasSubstr("classes[1]"));
  query.classes = {};
  query.min_confidence = 2;
  EXPECT_THAT(core->GetEdges(query).status().message(), HasSubstr("min_confidence"));
  query.min_confidence = 0;
  query.page_token = "garbage";
  EXPECT_THAT(core->GetEdges(query).status().message(), HasSubstr("page_token"));
  EXPECT_TRUE(ParseBbox("1,2,3", "bbox").status().message().find("bbox: expected") == 0);
  EXPECT_THAT(ParseBbox("1,2,x,4", "bbox").status().message(), HasSubstr("'x' is not a number"));
  EXPECT_TRUE(ParseBbox("9.5,47.1,9.6,47.2", "bbox").ok());
}

TEST_F(TilesCoreTest, PagesThroughAllEdgesOnce) {
  const geo::TileKey tile = TestProcessingTile();
  ASSERT_TRUE(PublishTile(*conn_, tile, 1, StripedEdges(tile, 10, {"lane_marking"})).ok());
  auto core = MakeCore();
  AreaQuery query = TileArea(tile);
  query.page_size = 3;
  std::vector<int64_t> ids;
  int pages = 0;
  do {
    auto page = core->GetEdges(query);
    ASSERT_TRUE(page.ok()) << page.status();
    for (const Edge& edge : page->edges) ids.push_back(edge.edge_id);
    query.page_token = page->next_page_token;
    ++pages;
  } while (!query.page_token.empty());
  EXPECT_EQ(pages, 4);
  ASSERT_EQ(ids.size(), 10u);
  EXPECT_TRUE(std::is_sorted(ids.begin(), ids.end()));
  EXPECT_EQ(std::set<int64_t>(ids.begin(), ids.end()).size(), 10u);

  // A token belongs to its query.
  query.page_token.clear();
  auto first = core->GetEdges(query);
  AreaQuery other = query;
  other.min_confidence = 0.5;
  other.page_token = first->next_page_token;
  EXPECT_THAT(core->GetEdges(other).status().message(), HasSubstr("another query"));
  // A republication in the area between pages refuses the old token: no mixed result.
  ASSERT_TRUE(PublishTile(*conn_, tile, 2, StripedEdges(tile, 10, {"lane_marking"})).ok());
  query.page_token = first->next_page_token;
  EXPECT_EQ(core->GetEdges(query).status().code(), absl::StatusCode::kAborted);
  query.page_size = 10000;
  query.page_token.clear();
  auto all = core->GetEdges(query);
  ASSERT_TRUE(all.ok());
  EXPECT_EQ(all->edges.size(), 10u);
  EXPECT_TRUE(all->next_page_token.empty());
}

TEST_F(TilesCoreTest, CacheHitsThenInvalidatesOnPublish) {
  const geo::TileKey tile = TestProcessingTile();
  ASSERT_TRUE(PublishTile(*conn_, tile, 1, StripedEdges(tile, 4, {"lane_marking"})).ok());
  auto core = MakeCore();
  core->StartListener();
  ASSERT_TRUE(core->WaitUntilListening(std::chrono::seconds(5)));
  const geo::TileKey parent{14, tile.x >> 2, tile.y >> 2};
  const geo::TileKey far{16, tile.x + 40, tile.y};
  auto first = core->GetTile(parent, TileFormat::kMvt);
  ASSERT_TRUE(first.ok());
  EXPECT_FALSE(first->cache_hit);
  ASSERT_TRUE(core->GetTile(far, TileFormat::kMvt).ok());
  auto second = core->GetTile(parent, TileFormat::kMvt);
  EXPECT_TRUE(second->cache_hit);
  EXPECT_EQ(second->content->etag, first->content->etag);

  ASSERT_TRUE(PublishTile(*conn_, tile, 2, StripedEdges(tile, 6, {"lane_marking"})).ok());
  ASSERT_TRUE(WaitFor([&] { return core->cache().stats().invalidated_entries >= 1; }));
  auto third = core->GetTile(parent, TileFormat::kMvt);
  EXPECT_FALSE(third->cache_hit);
  EXPECT_EQ(third->content->feature_count, 6);
  EXPECT_NE(third->content->etag, first->content->etag);
  // A tile the publication does not touch stays cached.
  EXPECT_TRUE(core->GetTile(far, TileFormat::kMvt)->cache_hit);
}

TEST_F(TilesCoreTest, LostListenerDropsTheCacheAndReconnects) {
  const geo::TileKey tile = TestProcessingTile();
  ASSERT_TRUE(PublishTile(*conn_, tile, 1, StripedEdges(tile, 4, {"lane_marking"})).ok());
  TilesCore::Options options;
  options.listen_retry_ms = 50;
  auto core = MakeCore(options);
  core->StartListener();
  ASSERT_TRUE(core->WaitUntilListening(std::chrono::seconds(5)));
  ASSERT_TRUE(core->GetTile(tile, TileFormat::kMvt).ok());
  ASSERT_TRUE(core->GetTile(tile, TileFormat::kMvt)->cache_hit);
  const int64_t clears = core->cache().stats().clears;
  ASSERT_TRUE(conn_->ExecScript("SELECT pg_terminate_backend(pid) FROM pg_stat_activity "
                                "WHERE query LIKE 'LISTEN%' AND pid <> pg_backend_pid()")
                  .ok());
  // Dropped on the loss, cleared again on the reconnect.
  ASSERT_TRUE(WaitFor([&] { return core->cache().stats().clears >= clears + 2 && core->listening(); }));
  EXPECT_FALSE(core->GetTile(tile, TileFormat::kMvt)->cache_hit);
  EXPECT_TRUE(core->GetTile(tile, TileFormat::kMvt)->cache_hit);
}

// Readers (cached and uncached, tiles and areas) race a publisher that republishes the tile
// with all edges of a version marked by their count: every answer must be one whole version.
TEST_F(TilesCoreTest, ReadersDuringPublicationsNeverSeeAMix) {
  const geo::TileKey tile = TestProcessingTile();
  auto edges_of = [&](int64_t version) { return StripedEdges(tile, static_cast<int>(4 + version % 5), {"lane_marking"}); };
  ASSERT_TRUE(PublishTile(*conn_, tile, 1, edges_of(1)).ok());
  auto core = MakeCore();
  core->StartListener();
  ASSERT_TRUE(core->WaitUntilListening(std::chrono::seconds(5)));
  std::atomic<bool> stop{false};
  std::atomic<int64_t> published{1};
  std::atomic<int> reads{0};
  std::atomic<int> mixes{0};
  std::thread publisher([&] {
    auto conn = db::testing::TestDatabase::Get().Connect();
    for (int64_t v = 2; v <= 60; ++v) {
      // Each version is read at least once before the next (however busy the machine), while
      // the readers keep racing the publications.
      const int reads_before = reads.load();
      for (int i = 0; i < 500 && reads.load() == reads_before; ++i) std::this_thread::sleep_for(std::chrono::milliseconds(1));
      if (!PublishTile(*conn, tile, v, edges_of(v)).ok()) ++mixes;
      published = v;
    }
    stop = true;
  });
  auto check = [&](const std::vector<Edge>& edges) {
    if (edges.empty()) {
      ++mixes;
      return;
    }
    const int64_t version = edges[0].tile_version;
    for (const Edge& edge : edges) {
      if (edge.tile_version != version) ++mixes;
    }
    if (static_cast<int64_t>(edges.size()) != 4 + version % 5) ++mixes;
    ++reads;
  };
  std::vector<std::thread> readers;
  for (int r = 0; r < 4; ++r) {
    readers.emplace_back([&, r] {
      while (!stop) {
        if (r == 0) {
          auto page = core->GetEdges(TileArea(tile));
          if (page.ok()) check(page->edges);
        } else {
          const geo::TileKey key = r == 1 ? tile : geo::TileKey{15, tile.x / 2, tile.y / 2};
          auto result = core->GetTile(key, TileFormat::kEdges);
          if (result.ok()) check(result->content->edges);
          auto mvt = core->GetTile(key, TileFormat::kMvt);
          if (mvt.ok() && (mvt->content->feature_count < 4 || mvt->content->feature_count > 8)) ++mixes;
        }
      }
    });
  }
  publisher.join();
  for (std::thread& reader : readers) reader.join();
  EXPECT_EQ(mixes.load(), 0);
  EXPECT_GT(reads.load(), 20);
  // Once the last NOTIFY is processed, the cache answers with the last version.
  ASSERT_TRUE(WaitFor([&] {
    auto result = core->GetTile(tile, TileFormat::kEdges);
    return result.ok() && !result->content->edges.empty() && result->content->edges[0].tile_version == 60;
  }));
  auto mvt = core->GetTile({15, tile.x / 2, tile.y / 2}, TileFormat::kMvt);
  EXPECT_EQ(mvt->content->feature_count, 4 + 60 % 5);
}

TEST_F(TilesCoreTest, DescribesTheMapInTileJson) {
  const geo::TileKey tile = TestProcessingTile();
  ASSERT_TRUE(PublishTile(*conn_, tile, 1, StripedEdges(tile, 2, {"lane_marking"})).ok());
  auto core = MakeCore();
  auto json = core->TileJson("http://localhost/tiles/{z}/{x}/{y}.mvt");
  ASSERT_TRUE(json.ok()) << json.status();
  EXPECT_THAT(*json, HasSubstr("\"tilejson\":\"3.0.0\""));
  EXPECT_THAT(*json, HasSubstr("\"vector_layers\""));
  EXPECT_THAT(*json, HasSubstr("\"id\":\"lane_marking\""));
  EXPECT_THAT(*json, HasSubstr("http://localhost/tiles/{z}/{x}/{y}.mvt"));
}

TEST(EdgesToGeoJson, WritesThreeDimensionalFeatures) {
  Edge line;
  line.edge_id = 7;
  line.semantic_class = "lane_marking";
  line.type = "dashed";
  line.points = {{9.5, 47.1, 451.25}, {9.6, 47.2, 452.5}};
  Edge ring = line;
  ring.edge_id = 8;
  ring.closed = true;
  ring.points = {{9.5, 47.1, 1}, {9.6, 47.1, 1}, {9.6, 47.2, 1}, {9.5, 47.1, 1}};
  const std::string json = EdgesToGeoJson({line, ring}, "p1.8.a.b");
  EXPECT_THAT(json, HasSubstr("\"type\":\"LineString\",\"coordinates\":[[9.500000000,47.100000000,451.250]"));
  EXPECT_THAT(json, HasSubstr("\"type\":\"Polygon\",\"coordinates\":[[[9.5"));
  EXPECT_THAT(json, HasSubstr("\"next_page_token\":\"p1.8.a.b\""));
  EXPECT_TRUE(nlohmann::json::accept(json));
}

}  // namespace
}  // namespace semedge::tiles
