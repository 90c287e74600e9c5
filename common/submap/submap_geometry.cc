#include "common/submap/submap_geometry.h"

#include <algorithm>
#include <cmath>

namespace semedge::submap {

geo::LocalFrame AnchorFrame(const Submap& submap) {
  return geo::LocalFrame(
      {submap.anchor.latitude_deg, submap.anchor.longitude_deg, submap.anchor.altitude_m});
}

geo::Rigid3d EnuFromAnchor(const Submap& submap) {
  return geo::Rigid3d(submap.anchor.enu_from_anchor, Eigen::Vector3d::Zero());
}

std::vector<geo::Wgs84> KeyframeTrack(const Submap& submap) {
  const geo::LocalFrame frame = AnchorFrame(submap);
  const geo::Rigid3d enu_from_anchor = EnuFromAnchor(submap);
  std::vector<geo::Wgs84> track;
  track.reserve(submap.keyframes.size());
  for (const Keyframe& kf : submap.keyframes) {
    track.push_back(frame.ToWgs84(enu_from_anchor * kf.anchor_from_vehicle.translation));
  }
  return track;
}

std::vector<geo::TileKey> TilesTouched(const Submap& submap, int z, double radius_m) {
  const geo::LocalFrame frame = AnchorFrame(submap);
  const geo::Rigid3d enu_from_anchor = EnuFromAnchor(submap);
  std::vector<geo::TileKey> tiles;
  // Corners of the square of half-size radius_m around each keyframe; tiles are far larger
  // than the radius, so the square's tile range covers its circle.
  for (const Keyframe& kf : submap.keyframes) {
    const Eigen::Vector3d center = enu_from_anchor * kf.anchor_from_vehicle.translation;
    const geo::Wgs84 sw = frame.ToWgs84(center + Eigen::Vector3d(-radius_m, -radius_m, 0.0));
    const geo::Wgs84 ne = frame.ToWgs84(center + Eigen::Vector3d(radius_m, radius_m, 0.0));
    const geo::LonLatBox box{sw.longitude_deg, sw.latitude_deg, ne.longitude_deg, ne.latitude_deg};
    for (const geo::TileKey& key : geo::TilesIntersecting(box, z)) tiles.push_back(key);
  }
  std::sort(tiles.begin(), tiles.end());
  tiles.erase(std::unique(tiles.begin(), tiles.end()), tiles.end());
  return tiles;
}

double TrackLengthMeters(const Submap& submap) {
  double length_m = 0.0;
  for (size_t i = 1; i < submap.keyframes.size(); ++i) {
    length_m += (submap.keyframes[i].anchor_from_vehicle.translation -
                 submap.keyframes[i - 1].anchor_from_vehicle.translation)
                    .norm();
  }
  return length_m;
}

}  // namespace semedge::submap
