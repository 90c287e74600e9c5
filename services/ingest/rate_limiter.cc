#include "services/ingest/rate_limiter.h"

#include <algorithm>
#include <cmath>

namespace semedge::ingest {

VehicleRateLimiter::VehicleRateLimiter(Options options, std::function<Clock::time_point()> now)
    : options_(options), now_(std::move(now)), last_sweep_(now_()) {}

std::chrono::milliseconds VehicleRateLimiter::TryAcquire(const std::string& vehicle_id) {
  if (!enabled()) return std::chrono::milliseconds(0);
  const Clock::time_point now = now_();
  std::lock_guard<std::mutex> lock(mutex_);
  DropFullBuckets(now);
  auto [it, inserted] = buckets_.try_emplace(vehicle_id, Bucket{options_.burst, now});
  Bucket& bucket = it->second;
  if (!inserted) {
    const double elapsed_s = std::chrono::duration<double>(now - bucket.updated).count();
    bucket.tokens = std::min(options_.burst, bucket.tokens + std::max(0.0, elapsed_s) * options_.rate_per_s);
    bucket.updated = now;
  }
  if (bucket.tokens >= 1.0) {
    bucket.tokens -= 1.0;
    return std::chrono::milliseconds(0);
  }
  const double wait_s = (1.0 - bucket.tokens) / options_.rate_per_s;
  return std::chrono::milliseconds(std::max<int64_t>(1, static_cast<int64_t>(std::ceil(wait_s * 1e3 - 1e-6))));
}

size_t VehicleRateLimiter::tracked_vehicles() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return buckets_.size();
}

void VehicleRateLimiter::DropFullBuckets(Clock::time_point now) {
  // A bucket that would be full again by now is the same as no bucket.
  const auto refill = std::chrono::duration<double>(options_.burst / options_.rate_per_s);
  if (now - last_sweep_ < refill) return;
  last_sweep_ = now;
  for (auto it = buckets_.begin(); it != buckets_.end();) {
    const double elapsed_s = std::chrono::duration<double>(now - it->second.updated).count();
    if (it->second.tokens + elapsed_s * options_.rate_per_s >= options_.burst) {
      it = buckets_.erase(it);
    } else {
      ++it;
    }
  }
}

}  // namespace semedge::ingest
