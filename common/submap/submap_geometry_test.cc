#include "common/submap/submap_geometry.h"

#include <gtest/gtest.h>

#include "common/submap/random_submap.h"

namespace semedge::submap {
namespace {

TEST(SubmapGeometry, TrackStartsAtAnchor) {
  const Submap submap = RandomSubmap(RandomSubmapOptions());
  const std::vector<geo::Wgs84> track = KeyframeTrack(submap);
  ASSERT_EQ(track.size(), submap.keyframes.size());
  EXPECT_NEAR(track.front().latitude_deg, submap.anchor.latitude_deg, 1e-9);
  EXPECT_NEAR(track.front().longitude_deg, submap.anchor.longitude_deg, 1e-9);
  EXPECT_NEAR(TrackLengthMeters(submap), 300.0, 5.0);
}

TEST(SubmapGeometry, TilesTouchedCoverEveryKeyframeAndItsSurroundings) {
  RandomSubmapOptions options;
  options.length_m = 1500.0;
  const Submap submap = RandomSubmap(options);
  const std::vector<geo::TileKey> tiles = TilesTouched(submap, geo::kProcessingZoom, 30.0);
  ASSERT_FALSE(tiles.empty());
  EXPECT_TRUE(std::is_sorted(tiles.begin(), tiles.end()));
  for (const geo::Wgs84& position : KeyframeTrack(submap)) {
    const geo::TileKey key =
        geo::TileContaining(position.longitude_deg, position.latitude_deg, geo::kProcessingZoom);
    EXPECT_TRUE(std::binary_search(tiles.begin(), tiles.end(), key)) << key.ToString();
  }
  // A 1.5 km drive touches a handful of 417 m tiles, not dozens.
  EXPECT_LE(tiles.size(), 20u);
}

TEST(SubmapGeometry, RadiusReachesNeighbouringTile) {
  RandomSubmapOptions options;
  options.length_m = 1.5;
  Submap submap = RandomSubmap(options);
  // Put the single keyframe 10 m from a tile's west edge.
  const geo::LonLatBox box = geo::TileBounds(
      geo::TileContaining(options.longitude_deg, options.latitude_deg, geo::kProcessingZoom));
  submap.anchor.longitude_deg = box.min_longitude_deg + 10.0 / 75800.0;
  submap.keyframes.resize(1);
  EXPECT_EQ(TilesTouched(submap, geo::kProcessingZoom, 5.0).size(), 1u);
  EXPECT_EQ(TilesTouched(submap, geo::kProcessingZoom, 20.0).size(), 2u);
}

}  // namespace
}  // namespace semedge::submap
