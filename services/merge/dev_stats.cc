// Temporary development tool (removed before handing over).
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>

#include "clients/vehicle_sim/app/world_spec.h"
#include "services/merge/merge_test_util.h"

using namespace semedge;

int main() {
  auto world = vehicle_sim::BuildWorld(vehicle_sim::WorldSpec{});
  merge::testing::Recording all;
  for (uint64_t seed : {28, 266, 207}) {
    const std::string dir = "/tmp/merge-dev2/" + std::to_string(seed);
    auto rec = merge::testing::LoadRecording(dir);
    merge::testing::Append(std::move(*rec), &all);
  }
  double s_lat = 0, s_along = 0, s_yaw = 0, s_odo_d = 0, s_odo_yaw = 0; int n = 0;
  for (const auto& s : all.submaps) {
    for (size_t k = 1; k < s.keyframes.size(); ++k) {
      const auto& ta = all.truth.at({s.submap_id, int(k - 1)});
      const auto& tb = all.truth.at({s.submap_id, int(k)});
      const auto tru = ta.Inverse() * tb;
      const Eigen::Vector3d fa = ta.rotation * Eigen::Vector3d::UnitX(), fb = tb.rotation * Eigen::Vector3d::UnitX();
      const double yaw = std::remainder(std::atan2(fb.y(), fb.x()) - std::atan2(fa.y(), fa.x()), 2 * M_PI);
      const double d = tru.translation.head<2>().norm();
      // arc model: chord along yaw/2
      const double half = yaw / 2;
      const double lateral = -std::sin(half) * tru.translation.x() + std::cos(half) * tru.translation.y();
      s_lat += lateral * lateral; 
      const auto& odo = s.keyframes[k].odometry;
      s_odo_d += std::pow(odo.distance_m - d, 2); s_odo_yaw += std::pow(odo.yaw_change_rad - yaw, 2);
      ++n;
      if (s.submap_id == "s28-0:0" && k < 12) std::printf("k %zu d %.3f yaw %.4f lateral %.4f odo d %.3f yaw %.4f\n", k, d, yaw, lateral, odo.distance_m, odo.yaw_change_rad);
    }
  }
  for (const auto& s : all.submaps) {
    if (s.session_id != "s28-0") continue;
    std::printf("%s:", s.submap_id.c_str());
    for (const auto& kf : s.keyframes) std::printf(" %zu", kf.observations.size());
    std::printf("\n");
  }
  std::printf("truth arc-model lateral rms %.4f m; odometry err rms distance %.4f m yaw %.5f rad\n", std::sqrt(s_lat / n), std::sqrt(s_odo_d / n), std::sqrt(s_odo_yaw / n));
  (void)s_along; (void)s_yaw;
  return 0;
}
// appended
