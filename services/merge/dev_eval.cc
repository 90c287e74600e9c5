// Temporary development tool (removed before handing over).
#include <cstdio>
#include <set>
#include <Eigen/Geometry>
#include <cstdlib>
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
  const auto truth0 = testing::TruthInTile(all, *world, frame);
  if (std::getenv("WARM_TRUTH")) for (auto& [id, pose] : truth0) request.previous[id] = frame.ToGlobal(pose);
  MergeCore::Options options;
  if (std::getenv("NO_BA")) options.bundle_adjustment = false;
  MergeCore core(options);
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
  {
    std::vector<Eigen::Vector3d> est, tru;
    for (const auto& kf : result->keyframes) { est.push_back(kf.tile_from_vehicle.translation); tru.push_back(truth.at(kf.id).translation); }
    Eigen::Matrix3Xd E(3, est.size()), T(3, est.size());
    for (size_t i = 0; i < est.size(); ++i) { E.col(i) = est[i]; T.col(i) = tru[i]; }
    const Eigen::Matrix4d sim = Eigen::umeyama(E, T, true);
    const Eigen::Matrix4d rig = Eigen::umeyama(E, T, false);
    const double scale = std::cbrt(sim.block<3,3>(0,0).determinant());
    double rs = 0, rr = 0;
    for (size_t i = 0; i < est.size(); ++i) {
      rs += ((sim.block<3,3>(0,0) * est[i] + sim.block<3,1>(0,3)) - tru[i]).squaredNorm();
      rr += ((rig.block<3,3>(0,0) * est[i] + rig.block<3,1>(0,3)) - tru[i]).squaredNorm();
    }
    const Eigen::AngleAxisd aa(Eigen::Matrix3d(rig.block<3,3>(0,0)));
    std::printf("global: scale error %.4f %%, rigid rotation %.4f mrad, residual rms after similarity %.4f m, after rigid %.4f m\n", 100 * (1 / scale - 1), 1000 * aa.angle(), std::sqrt(rs / est.size()), std::sqrt(rr / est.size()));
  }
  for (const std::string& a : names) for (const std::string& b : names) {
    if (!(a < b)) continue;
    for (double base : {1.0, 2.0, 3.5}) {
      auto e = testing::RelativeError(testing::AlignedPoses(*result), truth, session_of, a, b, base, true);
      std::printf("%s~%s baseline %.1f: %s\n", a.c_str(), b.c_str(), base, e.ToString().c_str());
    }
  }
  {
    const auto poses = testing::AlignedPoses(*result);
    const auto init = testing::InitialPoses(*result);
    for (const auto* p : {&init, &poses}) {
      double sx = 0, sy = 0, sz = 0, sr = 0; int n = 0;
      const KeyframeId* prev = nullptr;
      for (const auto& [id, pose] : *p) {
        auto nobs = [&](const KeyframeId& k) { for (auto* sm : request.submaps) if (sm->submap_id == k.submap_id) return sm->keyframes[k.keyframe_index].observations.size(); return size_t(0); };
        if (prev && prev->submap_id == id.submap_id && prev->keyframe_index + 1 == id.keyframe_index && nobs(*prev) >= 10 && nobs(id) >= 10) {
          const auto est = p->at(*prev).Inverse() * pose;
          const auto tr = truth.at(*prev).Inverse() * truth.at(id);
          const Eigen::Vector3d e = est.translation - tr.translation;
          sx += e.x() * e.x(); sy += e.y() * e.y(); sz += e.z() * e.z(); sr += std::pow(est.rotation.angularDistance(tr.rotation), 2); ++n;
          if (std::getenv("STEP_DEBUG") && p == &poses) { const Eigen::Vector3d rv = geo::RotationVectorFromQuaternion(tr.rotation.conjugate() * est.rotation); std::printf("  %s e %.3f %.3f %.3f r %.4f %.4f %.4f\n", id.ToString().c_str(), e.x(), e.y(), e.z(), rv.x(), rv.y(), rv.z()); }
        }
        prev = &id;
      }
      std::printf("per step %s: rms x %.4f y %.4f z %.4f rot %.5f\n", p == &init ? "initial" : "merged", std::sqrt(sx / n), std::sqrt(sy / n), std::sqrt(sz / n), std::sqrt(sr / n));
    }
  }
  std::printf("abs before %s\nabs after %s\n", testing::AbsoluteError(testing::InitialPoses(*result), truth).ToString().c_str(),
              testing::AbsoluteError(testing::AlignedPoses(*result), truth).ToString().c_str());
  return 0;
}
