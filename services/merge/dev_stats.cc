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
    absl::StatusOr<merge::testing::Recording> rec = std::filesystem::exists(dir) ? merge::testing::LoadRecording(dir)
        : merge::testing::RecordSessions(*world, seed, 2, 0.6, dir);
    if (!rec.ok()) { std::printf("%s\n", rec.status().ToString().c_str()); return 1; }
    merge::testing::Append(std::move(*rec), &all);
  }
  // Per step relative pose error of the frontend.
  double sum_t[3] = {0, 0, 0}, sum_r = 0, sum_d = 0; int n = 0;
  for (const auto& s : all.submaps) {
    double along = 0, sx = 0, sy = 0;
    for (size_t k = 1; k < s.keyframes.size(); ++k) {
      const auto est = s.keyframes[k - 1].anchor_from_vehicle.Inverse() * s.keyframes[k].anchor_from_vehicle;
      const auto& ta = all.truth.at({s.submap_id, int(k - 1)});
      const auto& tb = all.truth.at({s.submap_id, int(k)});
      const auto tru = ta.Inverse() * tb;
      const Eigen::Vector3d e = est.translation - tru.translation;
      for (int i = 0; i < 3; ++i) sum_t[i] += e[i] * e[i];
      sum_r += std::pow(est.rotation.angularDistance(tru.rotation), 2);
      sum_d += tru.translation.norm();
      if (s.submap_id == "s28-0:0" && k < 40) {
        const Eigen::Vector3d re = semedge::geo::RotationVectorFromQuaternion(tru.rotation.conjugate() * est.rotation);
        std::printf("  k %zu d %.2f e %.3f %.3f %.3f rot %.4f %.4f %.4f\n", k, tru.translation.norm(), e.x(), e.y(), e.z(), re.x(), re.y(), re.z());
      }
      along += e.x(); sx += est.translation.x(); sy += tru.translation.x();
      ++n;
    }
    std::printf("%s: %zu kf, %zu lm, scale error %.4f %%\n", s.submap_id.c_str(), s.keyframes.size(), s.landmarks.size(), 100 * (sx / sy - 1));
  }
  std::printf("per step: rms x %.4f y %.4f z %.4f m, rot %.5f rad, mean step %.2f m\n", std::sqrt(sum_t[0] / n),
              std::sqrt(sum_t[1] / n), std::sqrt(sum_t[2] / n), std::sqrt(sum_r / n), sum_d / n);
  return 0;
}
