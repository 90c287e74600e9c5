#pragma once

#include <vector>

#include "common/geo/local_frame.h"
#include "common/geo/tile_math.h"
#include "common/submap/submap.h"

namespace semedge::submap {

// The local ENU frame at the submap's anchor.
geo::LocalFrame AnchorFrame(const Submap& submap);

// enu_from_anchor as a rigid transform (translation zero: ENU's origin is the anchor).
geo::Rigid3d EnuFromAnchor(const Submap& submap);

// WGS84 positions of the keyframes (the vehicle origins) by the submap's own poses.
std::vector<geo::Wgs84> KeyframeTrack(const Submap& submap);

// How far from its keyframes a submap's camera sees (its contours reach 20 m ahead, and the
// margin covers the GPS error of the track), m: the default radius of the stored footprint
// and of the tiles a submap touches.
inline constexpr double kFootprintRadiusM = 40.0;

// Processing tiles of zoom `z` within `radius_m` of any keyframe: the tiles whose content the
// submap can have observed. Sorted, unique.
std::vector<geo::TileKey> TilesTouched(const Submap& submap, int z, double radius_m);

// Length of the keyframe track, metres.
double TrackLengthMeters(const Submap& submap);

}  // namespace semedge::submap
