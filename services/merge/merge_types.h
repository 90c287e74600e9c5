#pragma once

// Value types of the merge core (services/merge/merge_core.h).

#include <string>
#include <tuple>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "common/geo/local_frame.h"

namespace semedge::merge {

// One keyframe of one submap.
struct KeyframeId {
  std::string submap_id;
  int keyframe_index = 0;

  bool operator==(const KeyframeId& other) const {
    return keyframe_index == other.keyframe_index && submap_id == other.submap_id;
  }
  bool operator!=(const KeyframeId& other) const { return !(*this == other); }
  bool operator<(const KeyframeId& other) const {
    return std::tie(submap_id, keyframe_index) < std::tie(other.submap_id, other.keyframe_index);
  }
  // "submap_id#keyframe_index".
  std::string ToString() const { return submap_id + "#" + std::to_string(keyframe_index); }
};

// A vehicle pose in WGS84: the position of the vehicle origin and the vehicle's orientation
// relative to the east-north-up frame tangent to the ellipsoid at that position (the form in
// which poses leave a tile: independent of the tile's own frame).
struct GlobalPose {
  geo::Wgs84 position;
  Eigen::Quaterniond enu_from_vehicle = Eigen::Quaterniond::Identity();
};

}  // namespace semedge::merge
