#pragma once

// Simulated recordings for the merge tests: drives through the built-in town recorded with
// the vehicle simulator (clients/vehicle_sim/app/recorder.h), decoded, with their ground
// truth.

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "clients/vehicle_sim/world/world.h"
#include "common/geo/rigid3.h"
#include "common/submap/submap.h"
#include "services/merge/merge_core.h"
#include "services/merge/merge_types.h"
#include "services/merge/tile_frame.h"

namespace semedge::merge::testing {

struct Recording {
  // Sorted by submap id.
  std::vector<submap::Submap> submaps;
  // True world_from_vehicle per keyframe, in the world's ENU frame.
  std::map<KeyframeId, geo::Rigid3d> truth;
};

// Records `sessions` drives of `km_per_session` with the recorder's `seed` into `dir`
// (replacing it) and loads them.
absl::StatusOr<Recording> RecordSessions(const vehicle_sim::World& world,
                                         uint64_t seed,
                                         int sessions,
                                         double km_per_session,
                                         const std::string& dir);

// Loads DIR/submaps/*/*.submap and DIR/truth/*.csv.
absl::StatusOr<Recording> LoadRecording(const std::string& dir);

// Appends the submaps and truth of `other`.
void Append(Recording other, Recording* recording);

// The submaps of the given sessions (all when empty), for a MergeRequest.
std::vector<const submap::Submap*> SubmapsOf(const Recording& recording,
                                             const std::vector<std::string>& sessions = {});

// The true poses in the tile frame (the world's ENU frame converted through WGS84).
std::map<KeyframeId, geo::Rigid3d> TruthInTile(const Recording& recording,
                                               const vehicle_sim::World& world,
                                               const TileFrame& frame);

struct ErrorStats {
  int count = 0;
  double mean_m = 0.0;
  double median_m = 0.0;
  double p95_m = 0.0;
  double max_m = 0.0;
  std::string ToString() const;
};
ErrorStats Stats(std::vector<double> errors_m);

// A pose per keyframe, e.g. AlignedKeyframe::tile_from_vehicle or the initial pose.
using PoseMap = std::map<KeyframeId, geo::Rigid3d>;
PoseMap AlignedPoses(const MergeResult& result);
PoseMap InitialPoses(const MergeResult& result);

// Relative error between two sessions: for each keyframe of session b, the truly nearest
// keyframe of session a within max_baseline_m (and 30 deg); the error of the estimated
// offset between the two against the true one (horizontal, or 3D). With
// `observations` given, only pairs of keyframes with at least min_observations each.
ErrorStats RelativeError(const PoseMap& estimated,
                         const std::map<KeyframeId, geo::Rigid3d>& truth,
                         const std::map<KeyframeId, std::string>& session_of,
                         const std::string& session_a,
                         const std::string& session_b,
                         double max_baseline_m,
                         bool horizontal,
                         const std::map<KeyframeId, int>* observations = nullptr,
                         int min_observations = 0);

// Landmark observations per keyframe.
std::map<KeyframeId, int> ObservationCounts(const Recording& recording);

// Horizontal position error of every estimated keyframe.
ErrorStats AbsoluteError(const PoseMap& estimated, const std::map<KeyframeId, geo::Rigid3d>& truth);

std::map<KeyframeId, std::string> SessionOf(const MergeResult& result);

}  // namespace semedge::merge::testing
