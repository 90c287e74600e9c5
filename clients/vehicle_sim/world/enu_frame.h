// The world's local metric frame: East-North-Up around a WGS84 origin.
//
// Example:
//   EnuFrame frame({.latitude_deg = 47.14, .longitude_deg = 9.52, .altitude_m = 450.0});
//   Eigen::Vector3d point_in_enu = frame.ToEnu(47.141, 9.521, 455.0);
//   GeodeticPoint back = frame.ToGeodetic(point_in_enu);

#ifndef SEMEDGE_CLIENTS_VEHICLE_SIM_WORLD_ENU_FRAME_H_
#define SEMEDGE_CLIENTS_VEHICLE_SIM_WORLD_ENU_FRAME_H_

#include <GeographicLib/LocalCartesian.hpp>
#include <Eigen/Core>

namespace semedge::vehicle_sim {

// A WGS84 position.
struct GeodeticPoint {
  double latitude_deg = 0.0;
  double longitude_deg = 0.0;
  // Height above the WGS84 ellipsoid.
  double altitude_m = 0.0;
};

class EnuFrame {
 public:
  explicit EnuFrame(const GeodeticPoint& origin = GeodeticPoint());

  const GeodeticPoint& origin() const { return origin_; }
  Eigen::Vector3d ToEnu(double latitude_deg, double longitude_deg, double altitude_m) const;
  Eigen::Vector3d ToEnu(const GeodeticPoint& point) const;
  GeodeticPoint ToGeodetic(const Eigen::Vector3d& point_in_enu) const;

 private:
  GeodeticPoint origin_;
  GeographicLib::LocalCartesian local_cartesian_;
};

}  // namespace semedge::vehicle_sim

#endif  // SEMEDGE_CLIENTS_VEHICLE_SIM_WORLD_ENU_FRAME_H_
