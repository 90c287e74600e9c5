#include "common/geo/local_frame.h"

#include <gtest/gtest.h>

#include "common/geo/rigid3.h"

namespace semedge::geo {
namespace {

TEST(LocalFrame, OriginMapsToZero) {
  const LocalFrame frame({47.14, 9.52, 450.0});
  EXPECT_LT(frame.ToEnu({47.14, 9.52, 450.0}).norm(), 1e-9);
}

TEST(LocalFrame, AxesPointEastNorthUp) {
  const LocalFrame frame({47.14, 9.52, 450.0});
  const Eigen::Vector3d north = frame.ToEnu({47.141, 9.52, 450.0});
  const Eigen::Vector3d east = frame.ToEnu({47.14, 9.521, 450.0});
  // One millidegree of latitude is about 111.2 m; of longitude, 111.3 m * cos(47.14 deg).
  EXPECT_NEAR(north.y(), 111.2, 0.2);
  EXPECT_NEAR(north.x(), 0.0, 1e-6);
  EXPECT_NEAR(east.x(), 75.8, 0.2);
  EXPECT_NEAR(east.y(), 0.0, 0.01);
  EXPECT_NEAR(frame.ToEnu({47.14, 9.52, 451.0}).z(), 1.0, 1e-6);
}

TEST(LocalFrame, RoundTripsWithinMicrometres) {
  const LocalFrame frame({47.14, 9.52, 450.0});
  const Eigen::Vector3d point_in_enu(812.25, -433.5, 12.75);
  const Eigen::Vector3d back = frame.ToEnu(frame.ToWgs84(point_in_enu));
  EXPECT_LT((back - point_in_enu).norm(), 1e-6);
}

TEST(Rigid3d, ComposesAndInverts) {
  const Rigid3d b_from_a(Eigen::Quaterniond(Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitZ())),
                         Eigen::Vector3d(1, 2, 3));
  const Eigen::Vector3d p(0.5, -1.0, 2.0);
  EXPECT_LT(((b_from_a.Inverse() * b_from_a) * p - p).norm(), 1e-12);
  const Eigen::Vector3d rotation_vector(0.1, -0.2, 0.3);
  EXPECT_LT((RotationVectorFromQuaternion(QuaternionFromRotationVector(rotation_vector)) -
             rotation_vector)
                .norm(),
            1e-12);
}

}  // namespace
}  // namespace semedge::geo
