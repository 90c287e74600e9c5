// Temporary development tool (removed before handing over).
#include <cstdio>
#include <filesystem>

#include "clients/vehicle_sim/app/world_spec.h"
#include "services/merge/merge_test_util.h"

using namespace semedge;
using namespace semedge::merge;

int main(int argc, char** argv) {
  auto world = vehicle_sim::BuildWorld(vehicle_sim::WorldSpec{});
  testing::Recording all;
  for (uint64_t seed : {28, 266, 207}) {
    const std::string dir = "/tmp/merge-dev2/" + std::to_string(seed);
    auto rec = std::filesystem::exists(dir) ? testing::LoadRecording(dir) : testing::RecordSessions(*world, seed, 2, 0.6, dir);
    if (!rec.ok()) return 1;
    testing::Append(std::move(*rec), &all);
  }
  std::vector<std::string> sessions;
  for (int a = 1; a < argc; ++a) sessions.push_back(argv[a]);
  const vehicle_sim::GeodeticPoint o = world->frame().origin();
  const geo::TileKey tile = geo::TileContaining(o.longitude_deg, o.latitude_deg, geo::kProcessingZoom);
  const TileFrame frame = TileFrame::ForTile(tile);
  MergeRequest request;
  request.frame_origin = frame.origin();
  request.submaps = testing::SubmapsOf(all, sessions);
  MergeCore core(MergeCore::Options{});
  auto result = core.Merge(request);
  if (!result.ok()) { std::printf("%s\n", result.status().ToString().c_str()); return 1; }
  std::printf("%s\n", result->summary.BriefReport().c_str());
  const auto truth = testing::TruthInTile(all, *world, frame);
  const auto session_of = testing::SessionOf(*result);
  std::set<std::string> names;
  for (auto& [id, s] : session_of) names.insert(s);
  for (const std::string& a : names) for (const std::string& b : names) {
    if (!(a < b)) continue;
    auto before = testing::RelativeError(testing::InitialPoses(*result), truth, session_of, a, b, 5.0, true);
    auto after = testing::RelativeError(testing::AlignedPoses(*result), truth, session_of, a, b, 5.0, true);
    auto after3 = testing::RelativeError(testing::AlignedPoses(*result), truth, session_of, a, b, 5.0, false);
    if (before.count == 0) continue;
    std::printf("%s~%s rel before: %s\n   after: %s\n   3d: %s\n", a.c_str(), b.c_str(), before.ToString().c_str(), after.ToString().c_str(), after3.ToString().c_str());
  }
  std::printf("abs before %s\nabs after %s\n", testing::AbsoluteError(testing::InitialPoses(*result), truth).ToString().c_str(),
              testing::AbsoluteError(testing::AlignedPoses(*result), truth).ToString().c_str());
  return 0;
}
