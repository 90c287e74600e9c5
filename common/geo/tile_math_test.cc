#include "common/geo/tile_math.h"

#include <gtest/gtest.h>

namespace semedge::geo {
namespace {

TEST(TileMath, ContainsKnownPoints) {
  // Zoom 0 is the whole world; at zoom 1 the quadrants split at (0, 0).
  EXPECT_EQ(TileContaining(9.52, 47.14, 0), (TileKey{0, 0, 0}));
  EXPECT_EQ(TileContaining(-10.0, 10.0, 1), (TileKey{1, 0, 0}));
  EXPECT_EQ(TileContaining(10.0, -10.0, 1), (TileKey{1, 1, 1}));
  // Vaduz at zoom 16, computed by hand from the slippy-map formulas.
  EXPECT_EQ(TileContaining(9.52, 47.14, 16), (TileKey{16, 34501, 23013}));
}

TEST(TileMath, BoundsContainTheirPoint) {
  const TileKey key = TileContaining(9.5213, 47.1412, kProcessingZoom);
  const LonLatBox box = TileBounds(key);
  EXPECT_LE(box.min_longitude_deg, 9.5213);
  EXPECT_GE(box.max_longitude_deg, 9.5213);
  EXPECT_LE(box.min_latitude_deg, 47.1412);
  EXPECT_GE(box.max_latitude_deg, 47.1412);
  EXPECT_NEAR(box.max_longitude_deg - box.min_longitude_deg, 360.0 / 65536.0, 1e-12);
}

TEST(TileMath, NeighbouringTilesShareEdges) {
  const LonLatBox a = TileBounds(TileKey{16, 34501, 23012});
  const LonLatBox b = TileBounds(TileKey{16, 34502, 23013});
  EXPECT_DOUBLE_EQ(a.max_longitude_deg, b.min_longitude_deg);
  EXPECT_DOUBLE_EQ(a.min_latitude_deg, b.max_latitude_deg);
}

TEST(TileMath, IntersectingCoversBox) {
  const LonLatBox a = TileBounds(TileKey{16, 34501, 23012});
  LonLatBox box{a.max_longitude_deg - 1e-5, a.min_latitude_deg - 1e-5, a.max_longitude_deg + 1e-5,
                a.min_latitude_deg + 1e-5};
  const std::vector<TileKey> tiles = TilesIntersecting(box, 16);
  ASSERT_EQ(tiles.size(), 4u);
  EXPECT_EQ(tiles.front(), (TileKey{16, 34501, 23012}));
  EXPECT_EQ(tiles.back(), (TileKey{16, 34502, 23013}));
}

TEST(TileMath, ValidatesKeys) {
  EXPECT_TRUE(ValidateTileKey(TileKey{3, 7, 0}).ok());
  EXPECT_EQ(ValidateTileKey(TileKey{3, 8, 0}).message(), "x: 8 is outside [0, 7] at zoom 3");
  EXPECT_EQ(ValidateTileKey(TileKey{3, 0, -1}).message(), "y: -1 is outside [0, 7] at zoom 3");
  EXPECT_EQ(ValidateTileKey(TileKey{25, 0, 0}).message(), "z: 25 is outside [0, 24]");
}

TEST(TileMath, ProcessingTileSizeAtVaduz) {
  EXPECT_NEAR(TileSizeMeters(kProcessingZoom, 47.14), 416.5, 1.0);
}

}  // namespace
}  // namespace semedge::geo
