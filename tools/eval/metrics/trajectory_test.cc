#include "tools/eval/metrics/trajectory.h"

#include <cmath>
#include <cstdio>
#include <string>
#include <utility>
#include <vector>

#include <gtest/gtest.h>

namespace semedge::eval {
namespace {

// A curved, climbing trajectory of n poses, 0.1 s apart.
Trajectory Curve(int n, int64_t start_ns = 1'700'000'000'000'000'000) {
  Trajectory trajectory;
  for (int i = 0; i < n; ++i) {
    StampedPose pose;
    pose.stamp_ns = start_ns + int64_t{100'000'000} * i;
    pose.position_in_world = Eigen::Vector3d(3.0 * i, 2.0 * std::sin(0.5 * i), 0.01 * i * i);
    pose.world_from_body =
        Eigen::Quaterniond(Eigen::AngleAxisd(0.1 * i, Eigen::Vector3d::UnitZ()));
    trajectory.push_back(pose);
  }
  return trajectory;
}

TEST(Tum, RoundTripsExactStampsAndPoses) {
  Trajectory trajectory = Curve(5);
  trajectory[1].stamp_ns += 123'456'789;
  trajectory[2].stamp_ns = -1'500'000'001;
  trajectory[3].position_in_world = Eigen::Vector3d(4'500'000.123456789, -0.000000001, 1e-3);
  const std::string path = ::testing::TempDir() + "/trajectory_test_round_trip.tum";
  ASSERT_TRUE(WriteTum(path, trajectory).ok());
  const absl::StatusOr<Trajectory> back = ReadTum(path);
  std::remove(path.c_str());
  ASSERT_TRUE(back.ok()) << back.status();
  ASSERT_EQ(back->size(), trajectory.size());
  for (size_t i = 0; i < trajectory.size(); ++i) {
    EXPECT_EQ((*back)[i].stamp_ns, trajectory[i].stamp_ns) << i;
    EXPECT_LT(((*back)[i].position_in_world - trajectory[i].position_in_world).norm(), 2e-9)
        << i;
    EXPECT_LT((*back)[i].world_from_body.angularDistance(trajectory[i].world_from_body), 1e-8)
        << i;
  }
  const std::string text = FormatTum(trajectory);
  EXPECT_NE(text.find("\n-1.500000001 "), std::string::npos) << text;
  EXPECT_NE(text.find("\n1700000000.223456789 "), std::string::npos) << text;
}

TEST(Tum, ParsesCommentsTabsAndOtherNumberForms) {
  const absl::StatusOr<Trajectory> trajectory = ParseTum(
      "# timestamp tx ty tz qx qy qz qw\n"
      "\n"
      "1.5\t1 2 3  0 0 0 2\r\n"
      "2 1 2 3 0 0 0 1\n"
      "1e1 1 2 3 0 0 0 1\n"
      "0.1234567895 0 0 0 0 0 0 1\n");
  ASSERT_TRUE(trajectory.ok()) << trajectory.status();
  ASSERT_EQ(trajectory->size(), 4u);
  EXPECT_EQ((*trajectory)[0].stamp_ns, 1'500'000'000);
  EXPECT_DOUBLE_EQ((*trajectory)[0].world_from_body.w(), 1.0);  // normalized
  EXPECT_EQ((*trajectory)[1].stamp_ns, 2'000'000'000);
  EXPECT_EQ((*trajectory)[2].stamp_ns, 10'000'000'000);
  EXPECT_EQ((*trajectory)[3].stamp_ns, 123'456'790);  // rounded at the tenth decimal
}

TEST(Tum, RejectsBadLinesNamingThem) {
  EXPECT_EQ(ParseTum("1 2 3\n").status().message(), "line 1: 3 fields, need 8");
  EXPECT_EQ(ParseTum("# c\n1 0 0 0 0 0 0 0\n").status().message(), "line 2: zero quaternion");
  EXPECT_FALSE(ParseTum("x 0 0 0 0 0 0 1\n").ok());
  EXPECT_FALSE(ParseTum("1 0 nan 0 0 0 0 1\n").ok());
  EXPECT_EQ(ReadTum("/nonexistent/trajectory.tum").status().code(), absl::StatusCode::kNotFound);
}

TEST(MatchByStamp, NearestWithinMaxDiffFromTheShorterTrajectory) {
  Trajectory reference = Curve(4, 0);  // 0, 0.1, 0.2, 0.3 s
  Trajectory estimate = Curve(3, 0);
  estimate[0].stamp_ns = 4'000'000;    // 4 ms after the first
  estimate[1].stamp_ns = 150'000'000;  // halfway: ties go to the earlier (0.1 s)
  estimate[2].stamp_ns = 320'000'000;  // 20 ms off
  const std::vector<StampMatch> loose = MatchByStamp(reference, estimate, 60'000'000);
  ASSERT_EQ(loose.size(), 3u);
  EXPECT_EQ(loose[0].reference, 0u);
  EXPECT_EQ(loose[1].reference, 1u);
  EXPECT_EQ(loose[2].reference, 3u);
  EXPECT_EQ(loose[2].estimate, 2u);
  const std::vector<StampMatch> tight = MatchByStamp(reference, estimate, 10'000'000);
  ASSERT_EQ(tight.size(), 1u);
  EXPECT_EQ(tight[0].estimate, 0u);
  // Unsorted stamps take the linear search and agree.
  std::swap(reference[0], reference[3]);
  const std::vector<StampMatch> unsorted = MatchByStamp(reference, estimate, 60'000'000);
  ASSERT_EQ(unsorted.size(), 3u);
  EXPECT_EQ(unsorted[0].reference, 3u);
  EXPECT_EQ(unsorted[1].reference, 1u);
  EXPECT_EQ(unsorted[2].reference, 0u);
}

TEST(RotationErrors, SplitsTheErrorByBodyAxis) {
  std::vector<Eigen::Quaterniond> reference;
  std::vector<Eigen::Quaterniond> estimate;
  for (const StampedPose& pose : Curve(10)) {
    reference.push_back(pose.world_from_body);
    // Pitched up by 2 mrad in the body frame: whatever the heading, the error is pitch.
    estimate.push_back(pose.world_from_body * Eigen::AngleAxisd(0.002, Eigen::Vector3d::UnitY()));
  }
  // One pose rolled the other way instead, by 4 mrad.
  estimate[3] = reference[3] * Eigen::AngleAxisd(-0.004, Eigen::Vector3d::UnitX());
  const absl::StatusOr<RotationErrorStats> errors = ComputeRotationErrors(reference, estimate);
  ASSERT_TRUE(errors.ok()) << errors.status();
  EXPECT_EQ(errors->count, 10);
  EXPECT_NEAR(errors->mean_abs_rad.x(), 0.0004, 1e-9);
  EXPECT_NEAR(errors->mean_abs_rad.y(), 0.0018, 1e-9);
  EXPECT_NEAR(errors->mean_abs_rad.z(), 0.0, 1e-9);
  EXPECT_NEAR(errors->rms_angle_rad, std::sqrt((9 * 0.002 * 0.002 + 0.004 * 0.004) / 10), 1e-9);
  ASSERT_EQ(errors->errors_rad.size(), 10u);
  EXPECT_LT((errors->errors_rad[3] - Eigen::Vector3d(-0.004, 0, 0)).norm(), 1e-12);
  EXPECT_LT((errors->errors_rad[4] - Eigen::Vector3d(0, 0.002, 0)).norm(), 1e-12);

  // The quaternions' signs do not matter.
  for (Eigen::Quaterniond& rotation : estimate) rotation.coeffs() *= -1.0;
  const absl::StatusOr<RotationErrorStats> flipped = ComputeRotationErrors(reference, estimate);
  ASSERT_TRUE(flipped.ok());
  EXPECT_NEAR(flipped->mean_abs_rad.y(), 0.0018, 1e-9);
}

TEST(RotationErrors, RefusesDifferentSizes) {
  const absl::StatusOr<RotationErrorStats> errors =
      ComputeRotationErrors({Eigen::Quaterniond::Identity()}, {});
  EXPECT_EQ(errors.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(errors.status().message().find("estimate"), std::string::npos);
}

TEST(Ate, KnownOffsetIsRemovedByAlignment) {
  const Trajectory reference = Curve(20);
  Trajectory estimate = reference;
  for (StampedPose& pose : estimate) pose.position_in_world += Eigen::Vector3d(3.0, 4.0, 0.0);
  const absl::StatusOr<AteResult> ate = ComputeAte(reference, estimate, AteOptions());
  ASSERT_TRUE(ate.ok()) << ate.status();
  EXPECT_EQ(ate->num_matched, 20);
  EXPECT_NEAR(ate->unaligned.rmse_m, 5.0, 1e-12);
  EXPECT_NEAR(ate->unaligned.max_m, 5.0, 1e-12);
  ASSERT_TRUE(ate->has_alignment) << ate->message;
  EXPECT_LT(ate->aligned.rmse_m, 1e-9);
  EXPECT_LT((ate->reference_from_estimate.translation() - Eigen::Vector3d(-3, -4, 0)).norm(),
            1e-9);
  EXPECT_FALSE(ate->BriefReport().empty());
}

TEST(Ate, AlignmentRemovesARotationToo) {
  const Trajectory reference = Curve(30);
  const Eigen::Isometry3d estimate_from_reference(
      Eigen::Translation3d(10, -5, 2) *
      Eigen::AngleAxisd(0.4, Eigen::Vector3d(0.1, 0.2, 1).normalized()));
  Trajectory estimate = reference;
  for (StampedPose& pose : estimate) {
    pose.position_in_world = estimate_from_reference * pose.position_in_world;
  }
  const absl::StatusOr<AteResult> ate = ComputeAte(reference, estimate, AteOptions());
  ASSERT_TRUE(ate.ok());
  EXPECT_GT(ate->unaligned.rmse_m, 5.0);
  EXPECT_LT(ate->aligned.rmse_m, 1e-9);
  EXPECT_TRUE((ate->reference_from_estimate * estimate_from_reference)
                  .matrix()
                  .isApprox(Eigen::Matrix4d::Identity(), 1e-9));
}

// The numbers that evo 1.38.1 gives for these two files:
//   evo_ape tum ref.txt est.txt          rmse 3.559085 (not aligned)
//   evo_ape tum ref.txt est.txt --align  rmse 0.081129 (with SE(3) Umeyama alignment)
// The estimate is the reference rotated by 0.2 rad about z and shifted by (2, -1, 0.5) m, with
// 5 cm of noise, stamps off by -2 or +4 ms and one pose without a partner.
TEST(Ate, AgreesWithEvoApe) {
  const absl::StatusOr<Trajectory> reference = ParseTum(
      "1700000000.000000000 0.000 0.000 0.000 0.000000 0.000000 0.000000 1.000000\n"
      "1700000000.099999905 3.000 0.959 0.010 0.000250 0.004994 0.049979 0.998738\n"
      "1700000000.200000048 6.000 1.683 0.040 0.000998 0.009950 0.099828 0.994954\n"
      "1700000000.299999952 9.000 1.995 0.090 0.002241 0.014831 0.149421 0.988660\n"
      "1700000000.400000095 12.000 1.819 0.160 0.003973 0.019600 0.198630 0.979871\n"
      "1700000000.500000000 15.000 1.197 0.250 0.006184 0.024220 0.247327 0.968610\n"
      "1700000000.599999905 18.000 0.282 0.360 0.008864 0.028656 0.295387 0.954907\n"
      "1700000000.700000048 21.000 -0.702 0.490 0.011999 0.032871 0.342688 0.938797\n"
      "1700000000.799999952 24.000 -1.514 0.640 0.015573 0.036833 0.389107 0.920324\n"
      "1700000000.900000095 27.000 -1.955 0.810 0.019567 0.040506 0.434525 0.899536\n"
      "1700000001.000000000 30.000 -1.918 1.000 0.023961 0.043861 0.478826 0.876486\n"
      "1700000001.099999905 33.000 -1.411 1.210 0.028733 0.046865 0.521897 0.851235\n");
  const absl::StatusOr<Trajectory> estimate = ParseTum(
      "1700000000.003999949 2.102 -1.128 0.521 0.000000 0.000000 0.099833 0.995004\n"
      "1700000000.097999811 4.722 0.513 0.499 -0.000250 0.004994 0.149436 0.988759\n"
      "1700000000.197999954 7.445 1.829 0.497 -0.000000 0.010000 0.198659 0.980018\n"
      "1700000000.303999901 10.590 2.754 0.572 0.000750 0.014981 0.247376 0.968803\n"
      "1700000000.398000002 13.385 3.133 0.607 0.001997 0.019899 0.295461 0.955145\n"
      "1700000000.497999907 16.443 3.177 0.738 0.003736 0.024717 0.342791 0.939079\n"
      "1700000000.603999853 19.633 2.843 0.861 0.005959 0.029398 0.389243 0.920647\n"
      "1700000000.697999954 22.798 2.511 0.965 0.008657 0.033905 0.434699 0.899896\n"
      "1700000000.797999859 25.813 2.312 1.237 0.011818 0.038203 0.479042 0.876881\n"
      "1700000000.904000044 28.837 2.436 1.360 0.015425 0.042258 0.522158 0.851661\n"
      "1700000000.997999907 31.739 3.065 1.544 0.019463 0.046034 0.563937 0.824304\n"
      "1700000001.097999811 34.652 4.178 1.744 0.023911 0.049500 0.604271 0.794880\n"
      "1700000005.000000000 1 2 3 0 0 0 1\n");
  ASSERT_TRUE(reference.ok() && estimate.ok());
  const absl::StatusOr<AteResult> ate = ComputeAte(*reference, *estimate, AteOptions());
  ASSERT_TRUE(ate.ok()) << ate.status();
  EXPECT_EQ(ate->num_matched, 12);
  EXPECT_NEAR(ate->unaligned.rmse_m, 3.559084713799, 1e-9);
  EXPECT_NEAR(ate->unaligned.mean_m, 3.259227660155, 1e-9);
  EXPECT_NEAR(ate->unaligned.median_m, 2.788267951670, 1e-9);
  EXPECT_NEAR(ate->unaligned.std_m, 1.429866797740, 1e-9);
  EXPECT_NEAR(ate->unaligned.min_m, 1.522560343632, 1e-9);
  EXPECT_NEAR(ate->unaligned.max_m, 5.852450854129, 1e-9);
  ASSERT_TRUE(ate->has_alignment);
  EXPECT_NEAR(ate->aligned.rmse_m, 0.081129021990, 1e-9);
  EXPECT_NEAR(ate->aligned.mean_m, 0.070997525249, 1e-9);
  EXPECT_NEAR(ate->aligned.median_m, 0.060301627469, 1e-9);
  EXPECT_NEAR(ate->aligned.std_m, 0.039259006835, 1e-9);
  EXPECT_NEAR(ate->aligned.max_m, 0.155247951089, 1e-9);
  EXPECT_NEAR(ate->reference_from_estimate.translation().x(), -1.77294115, 1e-7);
  EXPECT_NEAR(ate->reference_from_estimate.linear()(0, 1), 1.99836060e-01, 1e-8);
}

TEST(Ate, CollinearPositionsHaveNoAlignment) {
  Trajectory reference = Curve(5);
  for (size_t i = 0; i < reference.size(); ++i) {
    reference[i].position_in_world = Eigen::Vector3d(static_cast<double>(i), 0, 0);
  }
  const absl::StatusOr<AteResult> ate = ComputeAte(reference, reference, AteOptions());
  ASSERT_TRUE(ate.ok());
  EXPECT_FALSE(ate->has_alignment);
  EXPECT_NEAR(ate->unaligned.rmse_m, 0.0, 1e-12);
  EXPECT_FALSE(ate->message.empty());
}

TEST(Ate, NoMatchIsNotFound) {
  EXPECT_EQ(ComputeAte(Curve(3, 0), Curve(3, 10'000'000'000), AteOptions()).status().code(),
            absl::StatusCode::kNotFound);
  AteOptions options;
  options.max_time_diff_s = -1.0;
  EXPECT_EQ(ComputeAte(Curve(3), Curve(3), options).status().code(),
            absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace semedge::eval
