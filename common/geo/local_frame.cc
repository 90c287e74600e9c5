#include "common/geo/local_frame.h"

#include <GeographicLib/LocalCartesian.hpp>

namespace semedge::geo {

struct LocalFrame::Impl {
  GeographicLib::LocalCartesian projection;
};

LocalFrame::LocalFrame(const Wgs84& origin)
    : origin_(origin),
      impl_(std::make_unique<Impl>(Impl{GeographicLib::LocalCartesian(
          origin.latitude_deg, origin.longitude_deg, origin.altitude_m)})) {}

LocalFrame::~LocalFrame() = default;

LocalFrame::LocalFrame(const LocalFrame& other)
    : origin_(other.origin_), impl_(std::make_unique<Impl>(*other.impl_)) {}

LocalFrame& LocalFrame::operator=(const LocalFrame& other) {
  origin_ = other.origin_;
  impl_ = std::make_unique<Impl>(*other.impl_);
  return *this;
}

Eigen::Vector3d LocalFrame::ToEnu(const Wgs84& position) const {
  Eigen::Vector3d enu;
  impl_->projection.Forward(
      position.latitude_deg, position.longitude_deg, position.altitude_m, enu.x(), enu.y(), enu.z());
  return enu;
}

Wgs84 LocalFrame::ToWgs84(const Eigen::Vector3d& point_in_enu) const {
  Wgs84 position;
  impl_->projection.Reverse(point_in_enu.x(),
                            point_in_enu.y(),
                            point_in_enu.z(),
                            position.latitude_deg,
                            position.longitude_deg,
                            position.altitude_m);
  return position;
}

}  // namespace semedge::geo
