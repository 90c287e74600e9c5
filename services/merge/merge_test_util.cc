#include "services/merge/merge_test_util.h"

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "clients/vehicle_sim/app/recorder.h"
#include "clients/vehicle_sim/app/world_spec.h"
#include "common/submap/codec.h"
#include "common/util/file.h"

namespace semedge::merge::testing {
namespace {

namespace fs = std::filesystem;

absl::Status ReadTruth(const fs::path& path, std::map<KeyframeId, geo::Rigid3d>* truth) {
  absl::StatusOr<std::string> text = util::ReadFileToString(path);
  if (!text.ok()) return text.status();
  bool header = true;
  for (absl::string_view line : absl::StrSplit(*text, '\n', absl::SkipEmpty())) {
    if (header) {
      header = false;
      continue;
    }
    const std::vector<std::string> fields = absl::StrSplit(line, ',');
    if (fields.size() != 10)
      return absl::InvalidArgumentError(absl::StrCat(path.string(), ": bad line ", line));
    KeyframeId id;
    id.submap_id = fields[0];
    double values[7];
    bool ok = absl::SimpleAtoi(fields[1], &id.keyframe_index);
    for (int i = 0; i < 7; ++i) ok = ok && absl::SimpleAtod(fields[3 + i], &values[i]);
    if (!ok) return absl::InvalidArgumentError(absl::StrCat(path.string(), ": bad line ", line));
    (*truth)[id] =
        geo::Rigid3d(Eigen::Quaterniond(values[3], values[4], values[5], values[6]).normalized(),
                     Eigen::Vector3d(values[0], values[1], values[2]));
  }
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<Recording> RecordSessions(const vehicle_sim::World& world,
                                         uint64_t seed,
                                         int sessions,
                                         double km_per_session,
                                         const std::string& dir) {
  vehicle_sim::Recorder::Options options;
  options.sessions = sessions;
  options.seed = seed;
  options.km_per_session = km_per_session;
  options.threads = 2;
  options.progress = false;
  fs::remove_all(dir);
  absl::StatusOr<vehicle_sim::RecordSummary> summary =
      vehicle_sim::Recorder(options).Record(vehicle_sim::WorldSpec{}, world, dir);
  if (!summary.ok()) return summary.status();
  return LoadRecording(dir);
}

absl::StatusOr<Recording> LoadRecording(const std::string& dir) {
  Recording recording;
  std::vector<fs::path> files;
  for (const auto& entry : fs::recursive_directory_iterator(fs::path(dir) / "submaps")) {
    if (entry.path().extension() == ".submap") files.push_back(entry.path());
  }
  std::sort(files.begin(), files.end());
  for (const fs::path& path : files) {
    absl::StatusOr<std::string> blob = util::ReadFileToString(path);
    if (!blob.ok()) return blob.status();
    absl::StatusOr<submap::Submap> decoded = submap::DecodeCompressed(*blob);
    if (!decoded.ok()) return decoded.status();
    recording.submaps.push_back(std::move(*decoded));
  }
  for (const auto& entry : fs::directory_iterator(fs::path(dir) / "truth")) {
    if (entry.path().extension() != ".csv") continue;
    if (absl::Status read = ReadTruth(entry.path(), &recording.truth); !read.ok()) return read;
  }
  std::sort(
      recording.submaps.begin(),
      recording.submaps.end(),
      [](const submap::Submap& a, const submap::Submap& b) { return a.submap_id < b.submap_id; });
  return recording;
}

void Append(Recording other, Recording* recording) {
  for (submap::Submap& submap : other.submaps) recording->submaps.push_back(std::move(submap));
  std::sort(
      recording->submaps.begin(),
      recording->submaps.end(),
      [](const submap::Submap& a, const submap::Submap& b) { return a.submap_id < b.submap_id; });
  recording->truth.insert(other.truth.begin(), other.truth.end());
}

std::vector<const submap::Submap*> SubmapsOf(const Recording& recording,
                                             const std::vector<std::string>& sessions) {
  std::vector<const submap::Submap*> submaps;
  for (const submap::Submap& submap : recording.submaps) {
    if (sessions.empty() ||
        std::find(sessions.begin(), sessions.end(), submap.session_id) != sessions.end()) {
      submaps.push_back(&submap);
    }
  }
  return submaps;
}

std::map<KeyframeId, geo::Rigid3d> TruthInTile(const Recording& recording,
                                               const vehicle_sim::World& world,
                                               const TileFrame& frame) {
  const vehicle_sim::GeodeticPoint origin = world.frame().origin();
  const Eigen::Quaterniond tile_from_world =
      frame.TileFromEnuAt(geo::Wgs84{origin.latitude_deg, origin.longitude_deg, origin.altitude_m});
  std::map<KeyframeId, geo::Rigid3d> truth;
  for (const auto& [id, world_from_vehicle] : recording.truth) {
    const vehicle_sim::GeodeticPoint p = world.frame().ToGeodetic(world_from_vehicle.translation);
    truth[id] =
        geo::Rigid3d((tile_from_world * world_from_vehicle.rotation).normalized(),
                     frame.ToTile(geo::Wgs84{p.latitude_deg, p.longitude_deg, p.altitude_m}));
  }
  return truth;
}

std::string ErrorStats::ToString() const {
  return absl::StrFormat(
      "n %d mean %.4f median %.4f p95 %.4f max %.4f m", count, mean_m, median_m, p95_m, max_m);
}

ErrorStats Stats(std::vector<double> errors_m) {
  ErrorStats stats;
  stats.count = static_cast<int>(errors_m.size());
  if (errors_m.empty()) return stats;
  std::sort(errors_m.begin(), errors_m.end());
  double sum = 0.0;
  for (double e : errors_m) sum += e;
  stats.mean_m = sum / errors_m.size();
  stats.median_m = errors_m[errors_m.size() / 2];
  stats.p95_m = errors_m[static_cast<size_t>(0.95 * (errors_m.size() - 1))];
  stats.max_m = errors_m.back();
  return stats;
}

PoseMap AlignedPoses(const MergeResult& result) {
  PoseMap poses;
  for (const AlignedKeyframe& keyframe : result.keyframes)
    poses[keyframe.id] = keyframe.tile_from_vehicle;
  return poses;
}

PoseMap InitialPoses(const MergeResult& result) {
  PoseMap poses;
  for (const AlignedKeyframe& keyframe : result.keyframes)
    poses[keyframe.id] = keyframe.initial_tile_from_vehicle;
  return poses;
}

std::map<KeyframeId, std::string> SessionOf(const MergeResult& result) {
  std::map<KeyframeId, std::string> sessions;
  for (const AlignedKeyframe& keyframe : result.keyframes)
    sessions[keyframe.id] = keyframe.session_id;
  return sessions;
}

ErrorStats RelativeError(const PoseMap& estimated,
                         const std::map<KeyframeId, geo::Rigid3d>& truth,
                         const std::map<KeyframeId, std::string>& session_of,
                         const std::string& session_a,
                         const std::string& session_b,
                         double max_baseline_m,
                         bool horizontal,
                         const std::map<KeyframeId, int>* observations,
                         int min_observations) {
  std::vector<KeyframeId> in_a;
  std::vector<KeyframeId> in_b;
  for (const auto& [id, session] : session_of) {
    if (estimated.count(id) == 0 || truth.count(id) == 0) continue;
    if (session == session_a) in_a.push_back(id);
    if (session == session_b) in_b.push_back(id);
  }
  std::vector<double> errors;
  for (const KeyframeId& b : in_b) {
    const geo::Rigid3d& true_b = truth.at(b);
    const KeyframeId* nearest = nullptr;
    double nearest_m = max_baseline_m;
    for (const KeyframeId& a : in_a) {
      const geo::Rigid3d& true_a = truth.at(a);
      const double d = (true_a.translation - true_b.translation).norm();
      if (d <= nearest_m &&
          true_a.rotation.angularDistance(true_b.rotation) < 30.0 * M_PI / 180.0) {
        nearest_m = d;
        nearest = &a;
      }
    }
    if (nearest == nullptr) continue;
    if (observations != nullptr &&
        (observations->at(b) < min_observations || observations->at(*nearest) < min_observations)) {
      continue;
    }
    Eigen::Vector3d error = (estimated.at(b).translation - estimated.at(*nearest).translation) -
                            (true_b.translation - truth.at(*nearest).translation);
    if (horizontal) error.z() = 0.0;
    errors.push_back(error.norm());
  }
  return Stats(errors);
}

std::map<KeyframeId, int> ObservationCounts(const Recording& recording) {
  std::map<KeyframeId, int> counts;
  for (const submap::Submap& submap : recording.submaps) {
    for (size_t k = 0; k < submap.keyframes.size(); ++k) {
      counts[KeyframeId{submap.submap_id, static_cast<int>(k)}] =
          static_cast<int>(submap.keyframes[k].observations.size());
    }
  }
  return counts;
}

ErrorStats AbsoluteError(const PoseMap& estimated,
                         const std::map<KeyframeId, geo::Rigid3d>& truth) {
  std::vector<double> errors;
  for (const auto& [id, pose] : estimated) {
    const auto it = truth.find(id);
    if (it == truth.end()) continue;
    errors.push_back((pose.translation - it->second.translation).head<2>().norm());
  }
  return Stats(errors);
}

}  // namespace semedge::merge::testing
