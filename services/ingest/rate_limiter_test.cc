#include "services/ingest/rate_limiter.h"

#include <gtest/gtest.h>

namespace semedge::ingest {
namespace {

using std::chrono::milliseconds;

class FakeClock {
 public:
  VehicleRateLimiter::Clock::time_point now() const { return now_; }
  void Advance(milliseconds d) { now_ += d; }

 private:
  VehicleRateLimiter::Clock::time_point now_{};
};

TEST(VehicleRateLimiterTest, DisabledAllowsEverything) {
  VehicleRateLimiter limiter(VehicleRateLimiter::Options{});
  for (int i = 0; i < 1000; ++i) EXPECT_EQ(limiter.TryAcquire("car-1"), milliseconds(0));
  EXPECT_EQ(limiter.tracked_vehicles(), 0u);
}

TEST(VehicleRateLimiterTest, BurstThenRateWithTheWaitToldExactly) {
  FakeClock clock;
  VehicleRateLimiter limiter({/*rate_per_s=*/2.0, /*burst=*/3.0}, [&] { return clock.now(); });
  for (int i = 0; i < 3; ++i) EXPECT_EQ(limiter.TryAcquire("car-1"), milliseconds(0)) << i;
  EXPECT_EQ(limiter.TryAcquire("car-1"), milliseconds(500));
  clock.Advance(milliseconds(499));
  EXPECT_EQ(limiter.TryAcquire("car-1"), milliseconds(1));
  clock.Advance(milliseconds(1));
  EXPECT_EQ(limiter.TryAcquire("car-1"), milliseconds(0));
  EXPECT_GT(limiter.TryAcquire("car-1"), milliseconds(0));
}

TEST(VehicleRateLimiterTest, OneVehicleOverItsRateDoesNotSlowAnother) {
  FakeClock clock;
  VehicleRateLimiter limiter({/*rate_per_s=*/1.0, /*burst=*/2.0}, [&] { return clock.now(); });
  EXPECT_EQ(limiter.TryAcquire("car-1"), milliseconds(0));
  EXPECT_EQ(limiter.TryAcquire("car-1"), milliseconds(0));
  EXPECT_GT(limiter.TryAcquire("car-1"), milliseconds(0));
  EXPECT_EQ(limiter.TryAcquire("car-2"), milliseconds(0));
  EXPECT_EQ(limiter.TryAcquire("car-2"), milliseconds(0));
}

TEST(VehicleRateLimiterTest, SustainedRateIsTheConfiguredOne) {
  FakeClock clock;
  VehicleRateLimiter limiter({/*rate_per_s=*/5.0, /*burst=*/5.0}, [&] { return clock.now(); });
  int allowed = 0;
  // A vehicle trying every 10 ms for 60 s gets the burst plus 5 per second.
  for (int step = 0; step < 6000; ++step) {
    if (limiter.TryAcquire("car-1") == milliseconds(0)) ++allowed;
    clock.Advance(milliseconds(10));
  }
  EXPECT_NEAR(allowed, 5 + 5 * 60, 2);
}

TEST(VehicleRateLimiterTest, IdleVehiclesAreForgotten) {
  FakeClock clock;
  VehicleRateLimiter limiter({/*rate_per_s=*/1.0, /*burst=*/2.0}, [&] { return clock.now(); });
  for (int i = 0; i < 100; ++i) limiter.TryAcquire("car-" + std::to_string(i));
  EXPECT_EQ(limiter.tracked_vehicles(), 100u);
  clock.Advance(milliseconds(2500));
  limiter.TryAcquire("car-new");
  EXPECT_EQ(limiter.tracked_vehicles(), 1u);
}

}  // namespace
}  // namespace semedge::ingest
