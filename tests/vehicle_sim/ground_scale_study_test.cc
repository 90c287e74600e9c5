// The ground registration on a drive's exact markings (MeasureGroundScaleBias): unbiased
// on the true ground, so that what the plane and the images add can be read off beside it.

#include "clients/vehicle_sim/app/ground_scale_study.h"

#include <cmath>
#include <cstdio>

#include <gtest/gtest.h>

#include "clients/vehicle_sim/app/world_spec.h"

namespace semedge::vehicle_sim {
namespace {

TEST(GroundScaleStudy, TheRegistrationIsUnbiasedOnTheTrueGround) {
  WorldSpec spec;
  spec.seed = 2;
  absl::StatusOr<World> world = BuildWorld(spec);
  ASSERT_TRUE(world.ok()) << world.status();
  absl::StatusOr<GroundScaleBias> bias =
      MeasureGroundScaleBias(*world, Recorder::Options(), /*drives=*/4, /*length_m=*/1000.0, /*seed=*/1);
  ASSERT_TRUE(bias.ok()) << bias.status();
  std::printf("%s\n", bias->BriefReport().c_str());
  // About 160 keyframe pairs a kilometre; about half register from all three views.
  EXPECT_GE(bias->common_pairs, 300) << bias->pairs;
  // Each guess was 1 % long; on the true ground the pairs come back to within a few
  // millionths on average (seen -6e-6, median 4e-6), where the plane under the car moves
  // them by a tenth of a percent (seen +0.14 %).
  EXPECT_LT(std::abs(bias->true_ground.weighted_mean), 2e-5);
  EXPECT_LT(std::abs(bias->true_ground.median), 2e-5);
}

TEST(GroundScaleStudy, RejectsInvalidArguments) {
  WorldSpec spec;
  absl::StatusOr<World> world = BuildWorld(spec);
  ASSERT_TRUE(world.ok()) << world.status();
  absl::StatusOr<GroundScaleBias> none = MeasureGroundScaleBias(*world, Recorder::Options(), 0, 1000.0, 1);
  EXPECT_EQ(none.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(none.status().message().find("drives"), std::string::npos) << none.status();
  absl::StatusOr<GroundScaleBias> empty = MeasureGroundScaleBias(*world, Recorder::Options(), 1, 0.0, 1);
  EXPECT_EQ(empty.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(empty.status().message().find("length_m"), std::string::npos) << empty.status();
}

}  // namespace
}  // namespace semedge::vehicle_sim
