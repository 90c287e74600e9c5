#pragma once

#include <memory>

#include <Eigen/Core>

namespace semedge::geo {

// A WGS84 position.
struct Wgs84 {
  double latitude_deg = 0.0;
  double longitude_deg = 0.0;
  double altitude_m = 0.0;
};

// A local east-north-up frame tangent to the WGS84 ellipsoid at an origin (GeographicLib's
// LocalCartesian). Exact both ways, not a flat-earth approximation.
//
//   LocalFrame frame({47.14, 9.52, 450.0});
//   Eigen::Vector3d point_in_enu = frame.ToEnu({47.141, 9.521, 451.0});
//   Wgs84 back = frame.ToWgs84(point_in_enu);
class LocalFrame {
 public:
  explicit LocalFrame(const Wgs84& origin);
  ~LocalFrame();
  LocalFrame(const LocalFrame& other);
  LocalFrame& operator=(const LocalFrame& other);

  const Wgs84& origin() const { return origin_; }

  Eigen::Vector3d ToEnu(const Wgs84& position) const;
  Wgs84 ToWgs84(const Eigen::Vector3d& point_in_enu) const;

 private:
  struct Impl;
  Wgs84 origin_;
  std::unique_ptr<Impl> impl_;
};

}  // namespace semedge::geo
