#include "services/merge/tile_frame.h"

#include <cmath>

namespace semedge::merge {
namespace {

// Columns: the east, north and up axes of the ENU frame at a geodetic position, in ECEF.
Eigen::Matrix3d EcefFromEnu(double latitude_deg, double longitude_deg) {
  const double latitude_rad = latitude_deg * M_PI / 180.0;
  const double longitude_rad = longitude_deg * M_PI / 180.0;
  const double sin_lat = std::sin(latitude_rad);
  const double cos_lat = std::cos(latitude_rad);
  const double sin_lon = std::sin(longitude_rad);
  const double cos_lon = std::cos(longitude_rad);
  Eigen::Matrix3d ecef_from_enu;
  ecef_from_enu << -sin_lon, -sin_lat * cos_lon, cos_lat * cos_lon,  //
      cos_lon, -sin_lat * sin_lon, cos_lat * sin_lon,                //
      0.0, cos_lat, sin_lat;
  return ecef_from_enu;
}

}  // namespace

TileFrame::TileFrame(const geo::Wgs84& origin)
    : local_(origin), ecef_from_tile_(EcefFromEnu(origin.latitude_deg, origin.longitude_deg)) {}

geo::Wgs84 TileFrame::TileCenter(const geo::TileKey& tile, double altitude_m) {
  const geo::LonLatBox box = geo::TileBounds(tile);
  return geo::Wgs84{0.5 * (box.min_latitude_deg + box.max_latitude_deg),
                    0.5 * (box.min_longitude_deg + box.max_longitude_deg),
                    altitude_m};
}

Eigen::Quaterniond TileFrame::TileFromEnuAt(const geo::Wgs84& position) const {
  const Eigen::Matrix3d tile_from_enu =
      ecef_from_tile_.transpose() * EcefFromEnu(position.latitude_deg, position.longitude_deg);
  return Eigen::Quaterniond(tile_from_enu).normalized();
}

geo::Rigid3d TileFrame::TileFromAnchor(const submap::AnchorPose& anchor) const {
  const geo::Wgs84 position{anchor.latitude_deg, anchor.longitude_deg, anchor.altitude_m};
  return geo::Rigid3d((TileFromEnuAt(position) * anchor.enu_from_anchor).normalized(),
                      ToTile(position));
}

GlobalPose TileFrame::ToGlobal(const geo::Rigid3d& tile_from_vehicle) const {
  GlobalPose pose;
  pose.position = ToWgs84(tile_from_vehicle.translation);
  pose.enu_from_vehicle =
      (TileFromEnuAt(pose.position).conjugate() * tile_from_vehicle.rotation).normalized();
  return pose;
}

geo::Rigid3d TileFrame::FromGlobal(const GlobalPose& pose) const {
  return geo::Rigid3d((TileFromEnuAt(pose.position) * pose.enu_from_vehicle).normalized(),
                      ToTile(pose.position));
}

}  // namespace semedge::merge
