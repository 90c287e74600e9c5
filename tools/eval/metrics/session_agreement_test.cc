#include "tools/eval/metrics/session_agreement.h"

#include <cmath>

#include <gtest/gtest.h>

namespace semedge::eval {
namespace {

struct Keyframes {
  std::vector<Eigen::Vector2d> reference;
  std::vector<Eigen::Vector2d> estimate;
  std::vector<int> session;

  // A drive along x at height y, a keyframe every `step_m` from x = 0 to x = 20.
  void Drive(int id, double y, double step_m, const Eigen::Vector2d& error) {
    for (double x = 0.0; x <= 20.0 + 1e-9; x += step_m) {
      reference.emplace_back(x, y);
      estimate.push_back(Eigen::Vector2d(x, y) + error);
      session.push_back(id);
    }
  }
};

TEST(InterSessionAgreementTest, MeasuresTheOffsetBetweenTwoSessions) {
  Keyframes k;
  k.Drive(0, 0.0, 2.0, Eigen::Vector2d::Zero());
  k.Drive(1, 3.0, 2.0, Eigen::Vector2d(0.05, 0.0));
  absl::StatusOr<SessionAgreement> agreement = InterSessionAgreement(k.reference, k.estimate, k.session, {});
  ASSERT_TRUE(agreement.ok()) << agreement.status();
  // Every keyframe of each drive pairs with the other drive's nearest keyframe.
  EXPECT_EQ(agreement->num_keyframes_paired, 22);
  ASSERT_EQ(agreement->errors_m.size(), 22u);
  for (double error : agreement->errors_m) EXPECT_NEAR(error, 0.05, 1e-12);
}

TEST(InterSessionAgreementTest, IgnoresWhatBothSessionsShare) {
  Keyframes k;
  k.Drive(0, 0.0, 2.0, Eigen::Vector2d(1.0, -2.0));
  k.Drive(1, 3.0, 2.0, Eigen::Vector2d(1.0, -2.0));
  absl::StatusOr<SessionAgreement> agreement = InterSessionAgreement(k.reference, k.estimate, k.session, {});
  ASSERT_TRUE(agreement.ok()) << agreement.status();
  ASSERT_EQ(agreement->errors_m.size(), 22u);
  for (double error : agreement->errors_m) EXPECT_NEAR(error, 0.0, 1e-12);
}

TEST(InterSessionAgreementTest, PairsTheNearestKeyframeOfEachOtherSessionWithinTheRadius) {
  Keyframes k;
  k.Drive(0, 0.0, 10.0, Eigen::Vector2d::Zero());  // x = 0, 10, 20
  // The other session's estimate errs by 0.01 m per metre of x: the pair tells which
  // keyframe was taken.
  for (double x = 0.0; x <= 20.0 + 1e-9; x += 1.0) {
    k.reference.emplace_back(x + 0.4, 1.0);
    k.estimate.emplace_back(x + 0.4 + 0.01 * x, 1.0);
    k.session.push_back(1);
  }
  // A third session 20 m away pairs with nobody.
  k.Drive(2, 30.0, 10.0, Eigen::Vector2d(0.5, 0.5));
  absl::StatusOr<SessionAgreement> agreement = InterSessionAgreement(k.reference, k.estimate, k.session, {});
  ASSERT_TRUE(agreement.ok()) << agreement.status();
  EXPECT_EQ(agreement->num_keyframes_paired, 3 + 21);
  ASSERT_EQ(agreement->errors_m.size(), 24u);
  // Session 0 at x = 0, 10, 20 takes session 1's keyframes at x + 0.4 (x = 0, 10, 20).
  EXPECT_NEAR(agreement->errors_m[0], 0.0, 1e-12);
  EXPECT_NEAR(agreement->errors_m[1], 0.10, 1e-12);
  EXPECT_NEAR(agreement->errors_m[2], 0.20, 1e-12);
  // Session 1's keyframe at x = 4 (reference 4.4) is nearest to session 0's at 0 (4.5 m
  // away) rather than at 10 (5.7 m).
  EXPECT_NEAR(agreement->errors_m[3 + 4], 0.04, 1e-12);

  // With a smaller radius fewer keyframes pair: of session 1 those within 2 m of x = 0, 10,
  // 20 (x + 0.4 = 0.4, 1.4; 8.4 .. 11.4; 18.4 .. 20.4).
  absl::StatusOr<SessionAgreement> near = InterSessionAgreement(k.reference, k.estimate, k.session, {2.0});
  ASSERT_TRUE(near.ok()) << near.status();
  EXPECT_EQ(near->num_keyframes_paired, 3 + 9);
}

TEST(InterSessionAgreementTest, RejectsBadInput) {
  Keyframes k;
  k.Drive(0, 0.0, 2.0, Eigen::Vector2d::Zero());
  EXPECT_EQ(InterSessionAgreement(k.reference, k.estimate, k.session, {0.0}).status().code(),
            absl::StatusCode::kInvalidArgument);
  std::vector<int> short_sessions(k.session.begin(), k.session.end() - 1);
  EXPECT_EQ(InterSessionAgreement(k.reference, k.estimate, short_sessions, {}).status().code(),
            absl::StatusCode::kInvalidArgument);
  k.estimate[3].x() = NAN;
  EXPECT_EQ(InterSessionAgreement(k.reference, k.estimate, k.session, {}).status().code(),
            absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace semedge::eval
