#include "services/merge/tile_frame.h"

#include <cmath>

#include <gtest/gtest.h>

#include "common/geo/local_frame.h"

namespace semedge::merge {
namespace {

const geo::TileKey kTile = geo::TileContaining(9.52, 47.14, geo::kProcessingZoom);

TEST(TileFrame, IsCentredOnTheTile) {
  const geo::LonLatBox box = geo::TileBounds(kTile);
  const geo::Wgs84 center = TileFrame::TileCenter(kTile, 450.0);
  EXPECT_DOUBLE_EQ(center.longitude_deg, 0.5 * (box.min_longitude_deg + box.max_longitude_deg));
  EXPECT_DOUBLE_EQ(center.latitude_deg, 0.5 * (box.min_latitude_deg + box.max_latitude_deg));
  const TileFrame frame = TileFrame::ForTile(kTile, 450.0);
  EXPECT_LT(frame.ToTile(center).norm(), 1e-9);
  EXPECT_LT(frame.TileFromEnuAt(center).angularDistance(Eigen::Quaterniond::Identity()), 1e-12);
}

TEST(TileFrame, RotationAgreesWithTheLocalFrames) {
  // 2 km away: the ENU axes there, mapped into the tile frame, must match what the exact
  // WGS84 conversion does to points 1 m along them.
  const TileFrame frame = TileFrame::ForTile(kTile, 0.0);
  const geo::Wgs84 far = frame.ToWgs84(Eigen::Vector3d(1500.0, -1300.0, 20.0));
  const geo::LocalFrame local(far);
  const Eigen::Quaterniond tile_from_enu = frame.TileFromEnuAt(far);
  EXPECT_GT(tile_from_enu.angularDistance(Eigen::Quaterniond::Identity()), 1e-4);
  for (int axis = 0; axis < 3; ++axis) {
    const Eigen::Vector3d step = Eigen::Vector3d::Unit(axis);
    const Eigen::Vector3d exact = frame.ToTile(local.ToWgs84(step)) - frame.ToTile(far);
    EXPECT_LT((tile_from_enu * step - exact).norm(), 1e-6) << "axis " << axis;
  }
}

TEST(TileFrame, RoundTripsGlobalPoses) {
  const TileFrame frame = TileFrame::ForTile(kTile, 450.0);
  const geo::Rigid3d tile_from_vehicle(
      Eigen::Quaterniond(Eigen::AngleAxisd(0.7, Eigen::Vector3d(0.1, 0.2, 1.0).normalized())),
      Eigen::Vector3d(-180.0, 230.0, 12.0));
  const GlobalPose global = frame.ToGlobal(tile_from_vehicle);
  const geo::Rigid3d back = frame.FromGlobal(global);
  EXPECT_LT((back.translation - tile_from_vehicle.translation).norm(), 1e-8);
  EXPECT_LT(back.rotation.angularDistance(tile_from_vehicle.rotation), 1e-12);
  // Another tile's frame places the same global pose at the same place on the ground.
  const TileFrame other(frame.ToWgs84(Eigen::Vector3d(400.0, 0.0, 0.0)));
  const GlobalPose again = other.ToGlobal(other.FromGlobal(global));
  EXPECT_NEAR(again.position.latitude_deg, global.position.latitude_deg, 1e-11);
  EXPECT_NEAR(again.position.longitude_deg, global.position.longitude_deg, 1e-11);
  EXPECT_LT(again.enu_from_vehicle.angularDistance(global.enu_from_vehicle), 1e-12);
}

TEST(TileFrame, PlacesAnchors) {
  const TileFrame frame = TileFrame::ForTile(kTile, 450.0);
  submap::AnchorPose anchor;
  const geo::Wgs84 position = frame.ToWgs84(Eigen::Vector3d(10.0, 20.0, 1.0));
  anchor.latitude_deg = position.latitude_deg;
  anchor.longitude_deg = position.longitude_deg;
  anchor.altitude_m = position.altitude_m;
  anchor.enu_from_anchor = Eigen::Quaterniond(Eigen::AngleAxisd(1.0, Eigen::Vector3d::UnitZ()));
  const geo::Rigid3d tile_from_anchor = frame.TileFromAnchor(anchor);
  EXPECT_LT((tile_from_anchor.translation - Eigen::Vector3d(10.0, 20.0, 1.0)).norm(), 1e-8);
  EXPECT_LT(tile_from_anchor.rotation.angularDistance(anchor.enu_from_anchor), 1e-5);
}

}  // namespace
}  // namespace semedge::merge
