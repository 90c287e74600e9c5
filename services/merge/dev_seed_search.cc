// Temporary development tool (removed before handing over).
#include <cmath>
#include <cstdio>
#include <random>
#include <string>

#include "clients/vehicle_sim/app/world_spec.h"
#include "clients/vehicle_sim/drive/drive_simulator.h"

using namespace semedge::vehicle_sim;

int main(int argc, char** argv) {
  const double km = std::atof(argv[1]);
  const int per_seed = std::atoi(argv[2]);
  auto world = BuildWorld(WorldSpec{});
  if (!world.ok()) return 1;
  std::vector<std::vector<semedge::geo::Rigid3d>> poses;
  std::vector<std::string> names;
  std::vector<uint64_t> seeds;
  if (std::string(argv[3]) == "scan") { for (uint64_t s = 1; s <= 300; ++s) seeds.push_back(s); }
  else for (int a = 3; a < argc; ++a) seeds.push_back(std::stoul(argv[a]));
  const bool scan = std::string(argv[3]) == "scan";
  if (scan) seeds.insert(seeds.begin(), 28);
  for (const uint64_t seed : seeds) {
    for (int i = 0; i < per_seed; ++i) {
      std::mt19937_64 rng(seed * 1'000'003 + i);
      DriveSimulator::Options o;
      o.length_m = km * 1000;
      auto drive = DriveSimulator(o).Simulate(*world, rng);
      if (!drive.ok()) return 2;
      poses.emplace_back();
      names.push_back("s" + std::to_string(seed) + "-" + std::to_string(i));
      for (size_t f = 0; f < drive->frames.size(); f += 10) poses.back().push_back(drive->frames[f].enu_from_vehicle);
    }
  }
  for (size_t i = 0; i < (scan ? 1 : poses.size()); ++i) {
    std::printf("%8s", names[i].c_str());
    for (size_t j = 0; j < poses.size(); ++j) {
      int n = 0;
      for (const auto& a : poses[i]) {
        for (const auto& b : poses[j]) {
          const double d = (a.translation - b.translation).head<2>().norm();
          if (d < 4.0 && a.rotation.angularDistance(b.rotation) < 0.5) { ++n; break; }
        }
      }
      if (!scan) std::printf(" %3d", i == j ? 0 : 100 * n / int(poses[i].size()));
      else if (100 * n / int(poses[i].size()) > 30) std::printf(" %s:%d", names[j].c_str(), 100 * n / int(poses[i].size()));
    }
    std::printf("\n");
  }
  return 0;
}
