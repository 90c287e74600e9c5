#include "clients/vehicle_sim/world/enu_frame.h"

namespace semedge::vehicle_sim {

EnuFrame::EnuFrame(const GeodeticPoint& origin)
    : origin_(origin),
      local_cartesian_(origin.latitude_deg, origin.longitude_deg, origin.altitude_m) {}

Eigen::Vector3d EnuFrame::ToEnu(double latitude_deg, double longitude_deg, double altitude_m) const {
  Eigen::Vector3d point_in_enu;
  local_cartesian_.Forward(latitude_deg,
                           longitude_deg,
                           altitude_m,
                           point_in_enu.x(),
                           point_in_enu.y(),
                           point_in_enu.z());
  return point_in_enu;
}

Eigen::Vector3d EnuFrame::ToEnu(const GeodeticPoint& point) const {
  return ToEnu(point.latitude_deg, point.longitude_deg, point.altitude_m);
}

GeodeticPoint EnuFrame::ToGeodetic(const Eigen::Vector3d& point_in_enu) const {
  GeodeticPoint point;
  local_cartesian_.Reverse(point_in_enu.x(),
                           point_in_enu.y(),
                           point_in_enu.z(),
                           point.latitude_deg,
                           point.longitude_deg,
                           point.altitude_m);
  return point;
}

}  // namespace semedge::vehicle_sim
