#pragma once

// The local frame of a merge: east-north-up at an origin, normally the centre of the
// processing tile (common/geo/tile_math.h, zoom 16). Poses inside a merge live in it;
// GlobalPose (WGS84 position, orientation against the local ENU there) is the form that
// leaves the tile, so that neighbouring tiles and re-merges can exchange poses exactly.
//
//   const TileFrame frame = TileFrame::ForTile(tile);
//   const geo::Rigid3d tile_from_anchor = frame.TileFromAnchor(submap.anchor);
//   const GlobalPose global = frame.ToGlobal(tile_from_vehicle);
//   const geo::Rigid3d back = frame.FromGlobal(global);

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "common/geo/local_frame.h"
#include "common/geo/rigid3.h"
#include "common/geo/tile_math.h"
#include "common/submap/submap.h"
#include "services/merge/merge_types.h"

namespace semedge::merge {

class TileFrame {
 public:
  explicit TileFrame(const geo::Wgs84& origin);

  // ENU at the centre of the tile's longitude and latitude range, at `altitude_m`.
  static geo::Wgs84 TileCenter(const geo::TileKey& tile, double altitude_m = 0.0);
  static TileFrame ForTile(const geo::TileKey& tile, double altitude_m = 0.0) {
    return TileFrame(TileCenter(tile, altitude_m));
  }

  const geo::Wgs84& origin() const { return local_.origin(); }

  Eigen::Vector3d ToTile(const geo::Wgs84& position) const { return local_.ToEnu(position); }
  geo::Wgs84 ToWgs84(const Eigen::Vector3d& point_in_tile) const {
    return local_.ToWgs84(point_in_tile);
  }

  // Rotation from the ENU frame tangent at `position` to the tile frame (they differ by the
  // angle between the two ellipsoid normals, about 1.6e-7 rad per metre apart).
  Eigen::Quaterniond TileFromEnuAt(const geo::Wgs84& position) const;

  // A submap's anchor (WGS84 position, orientation against the local ENU) in the tile frame.
  geo::Rigid3d TileFromAnchor(const submap::AnchorPose& anchor) const;

  GlobalPose ToGlobal(const geo::Rigid3d& tile_from_vehicle) const;
  geo::Rigid3d FromGlobal(const GlobalPose& pose) const;

 private:
  geo::LocalFrame local_;
  // Rotation of ECEF from the tile's ENU.
  Eigen::Matrix3d ecef_from_tile_;
};

}  // namespace semedge::merge
