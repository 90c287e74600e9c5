#pragma once

#include <chrono>
#include <cstdint>
#include <functional>
#include <mutex>
#include <string>
#include <unordered_map>

namespace semedge::ingest {

// A token bucket per vehicle: each vehicle may start `rate_per_s` uploads per second on
// average and `burst` at once. A vehicle over its rate is told how long to wait; the others
// are not slowed by it. Idle vehicles' buckets are dropped, so memory follows the vehicles
// active within a few refill periods, not all vehicles ever seen. Thread-safe.
//
//   VehicleRateLimiter limiter({/*rate_per_s=*/2.0, /*burst=*/10});
//   if (auto wait = limiter.TryAcquire("car-17"); wait > 0ms) ... RESOURCE_EXHAUSTED ...
class VehicleRateLimiter {
 public:
  using Clock = std::chrono::steady_clock;

  struct Options {
    // Uploads per second per vehicle on average; 0 turns the limit off.
    double rate_per_s = 0.0;
    // Uploads a vehicle may start at once after being idle.
    double burst = 10.0;
  };

  explicit VehicleRateLimiter(Options options, std::function<Clock::time_point()> now = Clock::now);

  // Takes one upload from the vehicle's bucket: zero when allowed, otherwise the time until
  // the bucket holds one again (nothing is taken then).
  std::chrono::milliseconds TryAcquire(const std::string& vehicle_id);

  bool enabled() const { return options_.rate_per_s > 0.0; }
  // Vehicles with a bucket now.
  size_t tracked_vehicles() const;

 private:
  struct Bucket {
    double tokens = 0.0;
    Clock::time_point updated;
  };
  void DropFullBuckets(Clock::time_point now);

  const Options options_;
  const std::function<Clock::time_point()> now_;
  mutable std::mutex mutex_;
  std::unordered_map<std::string, Bucket> buckets_;
  Clock::time_point last_sweep_;
};

}  // namespace semedge::ingest
