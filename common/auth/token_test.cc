#include "common/auth/token.h"

#include <gtest/gtest.h>

namespace semedge::auth {
namespace {

TEST(TokenAuthority, IssuedTokensVerifyToTheirVehicle) {
  const TokenAuthority authority("0123456789abcdef-secret");
  const std::string token = authority.Issue("car.17");
  const absl::StatusOr<std::string> vehicle = authority.Verify(token);
  ASSERT_TRUE(vehicle.ok()) << vehicle.status();
  EXPECT_EQ(*vehicle, "car.17");
}

TEST(TokenAuthority, RejectsForgeries) {
  const TokenAuthority authority("0123456789abcdef-secret");
  const TokenAuthority other("another-secret-of-16+");
  std::string token = authority.Issue("car-17");
  EXPECT_EQ(other.Verify(token).status().code(), absl::StatusCode::kUnauthenticated);
  // Claiming another vehicle with the same signature.
  std::string claimed = token;
  claimed.replace(4, 6, "car-18");
  EXPECT_EQ(authority.Verify(claimed).status().code(), absl::StatusCode::kUnauthenticated);
  token.back() = token.back() == '0' ? '1' : '0';
  EXPECT_EQ(authority.Verify(token).status().code(), absl::StatusCode::kUnauthenticated);
  EXPECT_EQ(authority.Verify("").status().code(), absl::StatusCode::kUnauthenticated);
  EXPECT_EQ(authority.Verify("sv1.").status().code(), absl::StatusCode::kUnauthenticated);
  EXPECT_EQ(authority.Verify("Bearer x").status().code(), absl::StatusCode::kUnauthenticated);
}

}  // namespace
}  // namespace semedge::auth
