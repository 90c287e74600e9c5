#include "clients/vehicle_sim/world/osm_world.h"

#include <cstdlib>
#include <filesystem>
#include <random>
#include <string>

#include <gtest/gtest.h>

#include "clients/vehicle_sim/world/shared_extract.h"

namespace semedge::vehicle_sim {
namespace {

TEST(OsmWorld, VaduzIsAPlausibleNetwork) {
  const std::string path = VaduzExtractPath();
  if (!std::filesystem::exists(path)) {
    GTEST_SKIP() << "OSM extract not found at " << path << " (set SEMEDGE_SHARED_DIR)";
  }
  OsmImportSummary import;
  absl::StatusOr<World> world =
      OsmWorldLoader::Load(path, kVaduzBox, OsmWorldLoader::Options(), /*seed=*/1, &import);
  ASSERT_TRUE(world.ok()) << world.status();
  const WorldSummary& summary = world->summary();
  RecordProperty("summary", summary.BriefReport());
  EXPECT_GT(import.ways_used, 50);
  EXPECT_GT(summary.num_roads, 100);
  EXPECT_LT(summary.num_roads, 2000);
  EXPECT_GT(summary.road_length_m, 10e3);
  EXPECT_LT(summary.road_length_m, 80e3);
  EXPECT_GT(summary.num_markings, 1000);
  EXPECT_GT(summary.num_crosswalk_bars, 0);
  EXPECT_GT(summary.num_boundaries, 0);
  EXPECT_GT(summary.num_landmarks, 1000);
  // The network lies in the box around the origin (about 1.5 km x 2.2 km).
  for (const Node& node : world->nodes()) {
    EXPECT_LT(std::abs(node.position_in_enu.x()), 800.0);
    EXPECT_LT(std::abs(node.position_in_enu.y()), 1150.0);
  }
  for (const Marking& marking : world->markings()) {
    for (const Eigen::Vector3d& p : marking.outline_in_enu) {
      ASSERT_NEAR(p.z(), world->GroundHeight(p.x(), p.y()), 1e-3);
    }
  }
  // Routes run through the imported graph.
  std::mt19937_64 rng(4);
  int routed = 0;
  for (const Lane& lane : world->lanes()) {
    if (!lane.road.valid() || lane.id.value % 25 != 0) continue;
    absl::StatusOr<Route> route = world->RandomRoute(lane.id, 300.0, rng);
    if (!route.ok()) continue;  // one-way dead ends at the box border exist
    EXPECT_NEAR(PolylineLength(route->path_in_enu), 300.0, 1e-6);
    ++routed;
  }
  EXPECT_GT(routed, 5);
}

TEST(OsmWorld, MissingFileIsNotFound) {
  absl::StatusOr<World> world =
      OsmWorld("/nonexistent/none.osm.pbf", kVaduzBox, OsmWorldLoader::Options(), 1);
  EXPECT_EQ(world.status().code(), absl::StatusCode::kNotFound);
}

TEST(OsmWorld, RejectsEmptyBox) {
  const GeoBox box{9.53, 47.13, 9.51, 47.15};
  EXPECT_EQ(OsmWorld(VaduzExtractPath(), box, OsmWorldLoader::Options(), 1).status().code(),
            absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace semedge::vehicle_sim
