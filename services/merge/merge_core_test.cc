// The merge core on drives recorded with the vehicle simulator in the built-in town: sessions
// pulled together (also where they drive a road the opposite ways), wrong closures rejected,
// absolute error against GPS averaging, determinism, warm start, region, speed.

#include "services/merge/merge_core.h"

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <limits>
#include <random>
#include <set>

#include <gtest/gtest.h>

#include "absl/strings/str_cat.h"
#include "clients/vehicle_sim/app/world_spec.h"
#include "common/submap/random_submap.h"
#include "services/merge/merge_test_util.h"

namespace semedge::merge {
namespace {

namespace fs = std::filesystem;

// Sessions that drive the same roads of the built-in town (world seed 1): the recorder's
// seeds 28, 266 and 207 each give two 0.6 km drives that share 30-80 % of their keyframes
// with the others (found by simulating routes only). s28-0 and s28-1 form the pair.
constexpr uint64_t kRecorderSeeds[] = {28, 266, 207};
constexpr double kKmPerSession = 0.6;
const char* const kSessionA = "s28-0";
const char* const kSessionB = "s28-1";

// Keyframes of a session with a keyframe of another within this distance (truth) are
// compared, m.
constexpr double kMaxBaselineM = 3.5;
// "Well observed": both keyframes of a pair see at least this many landmarks.
constexpr int kWellObserved = 15;

class MergeCoreSimTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    absl::StatusOr<vehicle_sim::World> world = vehicle_sim::BuildWorld(vehicle_sim::WorldSpec{});
    ASSERT_TRUE(world.ok()) << world.status();
    world_ = new vehicle_sim::World(std::move(*world));
    root_ = new fs::path(fs::temp_directory_path() / absl::StrCat("semedge-merge-", getpid()));
    recording_ = new testing::Recording();
    for (uint64_t seed : kRecorderSeeds) {
      absl::StatusOr<testing::Recording> recorded = testing::RecordSessions(
          *world_, seed, 2, kKmPerSession, (*root_ / absl::StrCat("seed", seed)).string());
      ASSERT_TRUE(recorded.ok()) << recorded.status();
      testing::Append(std::move(*recorded), recording_);
    }
    const vehicle_sim::GeodeticPoint origin = world_->frame().origin();
    tile_ = new geo::TileKey(
        geo::TileContaining(origin.longitude_deg, origin.latitude_deg, geo::kProcessingZoom));
    frame_ = new TileFrame(TileFrame::ForTile(*tile_));
    truth_ =
        new std::map<KeyframeId, geo::Rigid3d>(testing::TruthInTile(*recording_, *world_, *frame_));
    observations_ = new std::map<KeyframeId, int>(testing::ObservationCounts(*recording_));
  }

  static void TearDownTestSuite() {
    if (root_ != nullptr) fs::remove_all(*root_);
    delete observations_;
    delete truth_;
    delete frame_;
    delete tile_;
    delete recording_;
    delete root_;
    delete world_;
  }

  // The suite's setup recorded the drives (else every test fails here).
  void SetUp() override { ASSERT_NE(observations_, nullptr) << "no recording"; }

  static MergeRequest Request(const std::vector<const submap::Submap*>& submaps) {
    MergeRequest request;
    request.frame_origin = frame_->origin();
    request.submaps = submaps;
    return request;
  }

  static MergeRequest SessionsRequest(const std::vector<std::string>& sessions) {
    return Request(testing::SubmapsOf(*recording_, sessions));
  }

  // The relative error of session b against session a.
  static testing::ErrorStats Relative(const MergeResult& result,
                                      const testing::PoseMap& poses,
                                      const std::string& a,
                                      const std::string& b,
                                      bool well_observed_only) {
    return testing::RelativeError(poses,
                                  *truth_,
                                  testing::SessionOf(result),
                                  a,
                                  b,
                                  kMaxBaselineM,
                                  /*horizontal=*/true,
                                  well_observed_only ? observations_ : nullptr,
                                  kWellObserved);
  }

  // Copies of a session's submaps with anchor and GPS fixes moved by offset_in_tile.
  static std::vector<submap::Submap> Shifted(const std::string& session,
                                             const Eigen::Vector3d& offset_in_tile) {
    std::vector<submap::Submap> shifted;
    auto move = [&](double* latitude_deg, double* longitude_deg, double* altitude_m) {
      const geo::Wgs84 moved = frame_->ToWgs84(
          frame_->ToTile({*latitude_deg, *longitude_deg, *altitude_m}) + offset_in_tile);
      *latitude_deg = moved.latitude_deg;
      *longitude_deg = moved.longitude_deg;
      *altitude_m = moved.altitude_m;
    };
    for (const submap::Submap* original : testing::SubmapsOf(*recording_, {session})) {
      submap::Submap submap = *original;
      move(&submap.anchor.latitude_deg, &submap.anchor.longitude_deg, &submap.anchor.altitude_m);
      for (submap::Keyframe& keyframe : submap.keyframes) {
        if (keyframe.gps.has_value()) {
          move(
              &keyframe.gps->latitude_deg, &keyframe.gps->longitude_deg, &keyframe.gps->altitude_m);
        }
      }
      shifted.push_back(std::move(submap));
    }
    return shifted;
  }

  // The merge of all sessions, computed once (the GPS-averaging and speed tests share it).
  static const MergeResult& AllSessions() {
    static const MergeResult* result = [] {
      absl::StatusOr<MergeResult> merged =
          MergeCore(MergeCore::Options{}).Merge(SessionsRequest({}));
      EXPECT_TRUE(merged.ok()) << merged.status();
      return new MergeResult(merged.ok() ? std::move(*merged) : MergeResult{});
    }();
    return *result;
  }

  static vehicle_sim::World* world_;
  static fs::path* root_;
  static testing::Recording* recording_;
  static geo::TileKey* tile_;
  static TileFrame* frame_;
  static std::map<KeyframeId, geo::Rigid3d>* truth_;
  static std::map<KeyframeId, int>* observations_;
};

vehicle_sim::World* MergeCoreSimTest::world_ = nullptr;
fs::path* MergeCoreSimTest::root_ = nullptr;
testing::Recording* MergeCoreSimTest::recording_ = nullptr;
geo::TileKey* MergeCoreSimTest::tile_ = nullptr;
TileFrame* MergeCoreSimTest::frame_ = nullptr;
std::map<KeyframeId, geo::Rigid3d>* MergeCoreSimTest::truth_ = nullptr;
std::map<KeyframeId, int>* MergeCoreSimTest::observations_ = nullptr;

TEST_F(MergeCoreSimTest, RecordingHasOverlappingSessions) {
  ASSERT_EQ(recording_->submaps.size(), 12u);
  const std::vector<const submap::Submap*> submaps =
      testing::SubmapsOf(*recording_, {kSessionA, kSessionB});
  ASSERT_EQ(submaps.size(), 4u);
  // The pair shares most of its road: many keyframes of B have one of A near.
  MergeCore::Options options;
  options.bundle_adjustment = false;
  absl::StatusOr<MergeResult> result =
      MergeCore(options).Merge(SessionsRequest({kSessionA, kSessionB}));
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_GE(Relative(*result, testing::InitialPoses(*result), kSessionA, kSessionB, false).count,
            60);
}

TEST_F(MergeCoreSimTest, PullsTwoSessionsWithAKnownOffsetTogether) {
  // Session B's anchors and GPS fixes moved by (2.0, -1.5) m on top of its own GPS error.
  const std::vector<submap::Submap> shifted = Shifted(kSessionB, Eigen::Vector3d(2.0, -1.5, 0.0));
  std::vector<const submap::Submap*> submaps = testing::SubmapsOf(*recording_, {kSessionA});
  for (const submap::Submap& submap : shifted) submaps.push_back(&submap);
  // Every candidate pair tried, so that the registration figures below count them all
  // (SpacesClosuresAlongEachOverlap checks the default spacing against this).
  MergeCore::Options options;
  options.min_closure_spacing_m = 0.0;
  absl::StatusOr<MergeResult> result = MergeCore(options).Merge(Request(submaps));
  ASSERT_TRUE(result.ok()) << result.status();
  const MergeSummary& summary = result->summary;
  std::printf("%s\n", summary.BriefReport().c_str());
  ASSERT_TRUE(summary.success) << summary.reason;

  const testing::ErrorStats before =
      Relative(*result, testing::InitialPoses(*result), kSessionA, kSessionB, false);
  const testing::ErrorStats after =
      Relative(*result, testing::AlignedPoses(*result), kSessionA, kSessionB, false);
  const testing::ErrorStats well_observed =
      Relative(*result, testing::AlignedPoses(*result), kSessionA, kSessionB, true);
  std::printf(
      "relative error B vs A, horizontal: before %s\n  after %s\n  well observed (>= %d landmarks "
      "each): %s\n",
      before.ToString().c_str(),
      after.ToString().c_str(),
      kWellObserved,
      well_observed.ToString().c_str());
  EXPECT_GT(before.mean_m, 1.0);
  ASSERT_GE(after.count, 60);
  ASSERT_GE(well_observed.count, 30);
  // Measured: well observed mean 1.8 cm, median 1.8 cm, p95 3.4 cm; all pairs mean 2.4 cm,
  // median 1.9 cm, p95 4.8 cm (keyframes near the submap ends see few uploaded landmarks
  // and keep much of the frontend's error). The 2 cm target holds only narrowly, so the
  // bounds leave room for frontend changes.
  EXPECT_LT(well_observed.mean_m, 0.025);
  EXPECT_LT(well_observed.median_m, 0.025);
  EXPECT_LT(after.median_m, 0.03);
  EXPECT_LT(after.mean_m, 0.04);

  // Both sessions registered, their pair mostly.
  bool found_pair = false;
  for (const SessionPairSummary& pair : summary.session_pairs) {
    if (pair.session_a == kSessionA && pair.session_b == kSessionB) {
      found_pair = true;
      EXPECT_GT(pair.num_accepted, 30);
      EXPECT_GT(pair.success_rate(), 0.3);
    }
  }
  EXPECT_TRUE(found_pair);
  EXPECT_GT(summary.num_inter_session_observations, 1000);
}

// Candidates beside three verified closures of the same two submaps are left untried: about
// half the closures, the same agreement between the sessions.
TEST_F(MergeCoreSimTest, SpacesClosuresAlongEachOverlap) {
  const std::vector<submap::Submap> shifted = Shifted(kSessionB, Eigen::Vector3d(2.0, -1.5, 0.0));
  std::vector<const submap::Submap*> submaps = testing::SubmapsOf(*recording_, {kSessionA});
  for (const submap::Submap& submap : shifted) submaps.push_back(&submap);
  MergeCore::Options every;
  every.min_closure_spacing_m = 0.0;
  absl::StatusOr<MergeResult> dense = MergeCore(every).Merge(Request(submaps));
  absl::StatusOr<MergeResult> spaced = MergeCore(MergeCore::Options{}).Merge(Request(submaps));
  ASSERT_TRUE(dense.ok() && spaced.ok());
  ASSERT_TRUE(dense->summary.success && spaced->summary.success);
  EXPECT_EQ(dense->summary.num_pairs_covered, 0);
  EXPECT_GT(spaced->summary.num_pairs_covered, 0);
  // Every candidate is either tried or covered, and the covered ones are most of them.
  EXPECT_EQ(spaced->summary.num_pairs_tried + spaced->summary.num_pairs_covered, dense->summary.num_pairs_tried);
  EXPECT_LT(spaced->summary.num_closures_verified, 0.6 * dense->summary.num_closures_verified);
  const testing::ErrorStats dense_error =
      Relative(*dense, testing::AlignedPoses(*dense), kSessionA, kSessionB, false);
  const testing::ErrorStats spaced_error =
      Relative(*spaced, testing::AlignedPoses(*spaced), kSessionA, kSessionB, false);
  std::printf("closures verified: %d of %d pairs tried (%d covered) against %d of %d\n  spaced %s\n  every  %s\n",
              spaced->summary.num_closures_verified, spaced->summary.num_pairs_tried,
              spaced->summary.num_pairs_covered, dense->summary.num_closures_verified, dense->summary.num_pairs_tried,
              spaced_error.ToString().c_str(), dense_error.ToString().c_str());
  EXPECT_LT(spaced_error.median_m, 0.03);
  EXPECT_LT(spaced_error.mean_m, 0.04);
  EXPECT_LT(spaced_error.mean_m, dense_error.mean_m + 0.005);
}

// Session B uploads the first 128 bits of each descriptor and A all 256: the merge compares
// the 128 that both send. (Were A's other 128 bits compared with B's zeros, every distance
// would grow by about 64 bits, beyond the limit, and no closure would be found.)
TEST_F(MergeCoreSimTest, MatchesSessionsThatSendFewerDescriptorBits) {
  std::vector<submap::Submap> cut = Shifted(kSessionB, Eigen::Vector3d(2.0, -1.5, 0.0));
  for (submap::Submap& submap : cut) submap::KeepDescriptorBits(128, &submap);
  std::vector<const submap::Submap*> submaps = testing::SubmapsOf(*recording_, {kSessionA});
  for (const submap::Submap& submap : cut) submaps.push_back(&submap);
  MergeCore::Options options;  // every candidate tried, as PullsTwoSessionsWithAKnownOffsetTogether
  options.min_closure_spacing_m = 0.0;
  absl::StatusOr<MergeResult> result = MergeCore(options).Merge(Request(submaps));
  ASSERT_TRUE(result.ok()) << result.status();
  ASSERT_TRUE(result->summary.success) << result->summary.reason;
  const testing::ErrorStats after =
      Relative(*result, testing::AlignedPoses(*result), kSessionA, kSessionB, false);
  std::printf("%s\nrelative error B vs A, horizontal: %s\n", result->summary.BriefReport().c_str(),
              after.ToString().c_str());
  ASSERT_GE(after.count, 60);
  // As PullsTwoSessionsWithAKnownOffsetTogether's bounds.
  EXPECT_LT(after.median_m, 0.03);
  EXPECT_LT(after.mean_m, 0.04);
  int accepted = 0;
  for (const SessionPairSummary& pair : result->summary.session_pairs) {
    if (pair.session_a == kSessionA && pair.session_b == kSessionB) accepted = pair.num_accepted;
  }
  EXPECT_GT(accepted, 30);
}

// Pairs of keyframes of different sessions driving a road the opposite ways (truth: within
// 6 m, headings over 150 deg apart): the error of their estimated horizontal offset.
testing::ErrorStats OppositeDirectionError(const testing::PoseMap& estimated,
                                           const std::map<KeyframeId, geo::Rigid3d>& truth,
                                           const std::map<KeyframeId, std::string>& session_of) {
  auto heading = [](const geo::Rigid3d& pose) {
    const Eigen::Vector3d forward = pose.rotation * Eigen::Vector3d::UnitX();
    return std::atan2(forward.y(), forward.x());
  };
  std::vector<double> errors_m;
  for (const auto& [a, pose_a] : estimated) {
    for (const auto& [b, pose_b] : estimated) {
      if (!(a < b) || session_of.at(a) == session_of.at(b)) continue;
      const geo::Rigid3d& true_a = truth.at(a);
      const geo::Rigid3d& true_b = truth.at(b);
      const Eigen::Vector2d true_offset = (true_b.translation - true_a.translation).head<2>();
      if (true_offset.norm() > 6.0) continue;
      if (std::abs(std::remainder(heading(true_a) - heading(true_b), 2.0 * M_PI)) < 150.0 * M_PI / 180.0) {
        continue;
      }
      errors_m.push_back(((pose_b.translation - pose_a.translation).head<2>() - true_offset).norm());
    }
  }
  return testing::Stats(errors_m);
}

TEST_F(MergeCoreSimTest, RegistersSessionsDrivingTheOtherWay) {
  // Drives s318-1 and s352-1 share 116 keyframes of road driven the opposite ways and none
  // driven the same way (found by recording the routes of seeds 300-359).
  testing::Recording recording;
  for (const uint64_t seed : {318, 352}) {
    absl::StatusOr<testing::Recording> recorded = testing::RecordSessions(
        *world_, seed, 2, kKmPerSession, (*root_ / absl::StrCat("opposite", seed)).string());
    ASSERT_TRUE(recorded.ok()) << recorded.status();
    testing::Append(std::move(*recorded), &recording);
  }
  const std::map<KeyframeId, geo::Rigid3d> truth = testing::TruthInTile(recording, *world_, *frame_);
  const MergeRequest request = Request(testing::SubmapsOf(recording, {"s318-1", "s352-1"}));
  const MergeCore core(MergeCore::Options{});
  absl::StatusOr<LoopClosureSet> closures = core.FindLoopClosures(request);
  ASSERT_TRUE(closures.ok()) << closures.status();
  // Verified closures between keyframes that truly face opposite ways are right.
  std::vector<double> closure_errors_m;
  for (const LoopClosure& closure : closures->closures) {
    const geo::Rigid3d true_reference_from_query = truth.at(closure.reference).Inverse() * truth.at(closure.query);
    const Eigen::Vector3d forward = true_reference_from_query.rotation * Eigen::Vector3d::UnitX();
    if (forward.x() > std::cos(150.0 * M_PI / 180.0)) continue;
    closure_errors_m.push_back(
        (closure.reference_from_query.translation - true_reference_from_query.translation).norm());
  }
  const testing::ErrorStats closure_error = testing::Stats(closure_errors_m);
  std::printf("opposite-direction closures: %s\n", closure_error.ToString().c_str());
  EXPECT_GE(closure_error.count, 12);
  EXPECT_LT(closure_error.median_m, 0.3);

  // Without them, the two ways of the road are held together only by GPS.
  absl::StatusOr<MergeResult> with = core.Optimize(request, *closures);
  ASSERT_TRUE(with.ok()) << with.status();
  MergeCore::Options same_way_only;
  same_way_only.max_opposite_candidates_per_keyframe = 0;
  absl::StatusOr<MergeResult> without = MergeCore(same_way_only).Merge(request);
  ASSERT_TRUE(without.ok()) << without.status();
  const testing::ErrorStats error_with =
      OppositeDirectionError(testing::AlignedPoses(*with), truth, testing::SessionOf(*with));
  const testing::ErrorStats error_without =
      OppositeDirectionError(testing::AlignedPoses(*without), truth, testing::SessionOf(*without));
  std::printf("opposite-direction keyframe pairs, offset error: with %s\n  without %s\n",
              error_with.ToString().c_str(), error_without.ToString().c_str());
  ASSERT_GE(error_with.count, 50);
  EXPECT_LT(error_with.mean_m, 0.2);
  EXPECT_GT(error_without.mean_m, 1.0);
}

TEST_F(MergeCoreSimTest, JoinsASessionsSubmapsByTheirOdometry) {
  // Session A's two submaps without GPS, the second moved 3 m off, no matching: only the
  // odometry from the first submap's last keyframe to the second's first joins them.
  std::vector<submap::Submap> submaps;
  for (const submap::Submap* original : testing::SubmapsOf(*recording_, {kSessionA})) submaps.push_back(*original);
  ASSERT_EQ(submaps.size(), 2u);
  ASSERT_EQ(submaps[1].sequence, 1u);
  ASSERT_GT(submaps[1].keyframes.front().odometry.distance_m, 1.0);
  for (submap::Submap& submap : submaps) {
    for (submap::Keyframe& keyframe : submap.keyframes) keyframe.gps.reset();
  }
  const KeyframeId last{submaps[0].submap_id, static_cast<int>(submaps[0].keyframes.size()) - 1};
  const KeyframeId first{submaps[1].submap_id, 0};
  // Sideways, so that the rough distance across the boundary stays near the odometry's.
  const Eigen::Vector3d sideways = truth_->at(last).rotation * Eigen::Vector3d::UnitY();
  const submap::AnchorPose& anchor = submaps[1].anchor;
  const geo::Wgs84 moved = frame_->ToWgs84(
      frame_->ToTile({anchor.latitude_deg, anchor.longitude_deg, anchor.altitude_m}) + 3.0 * sideways);
  submaps[1].anchor.latitude_deg = moved.latitude_deg;
  submaps[1].anchor.longitude_deg = moved.longitude_deg;
  const Eigen::Vector3d true_step = truth_->at(first).translation - truth_->at(last).translation;
  int num_links = -1;
  int num_groups = -1;
  auto step_error = [&](const MergeCore::Options& options) {
    absl::StatusOr<MergeResult> result = MergeCore(options).Merge(Request({&submaps[0], &submaps[1]}));
    EXPECT_TRUE(result.ok()) << result.status();
    if (!result.ok()) return -1.0;
    EXPECT_TRUE(result->summary.success) << result->summary.reason;
    num_links = result->summary.num_submap_links;
    num_groups = result->summary.num_joined_groups;
    const Eigen::Vector3d step =
        result->Find(first)->tile_from_vehicle.translation - result->Find(last)->tile_from_vehicle.translation;
    return (step - true_step).head<2>().norm();
  };
  MergeCore::Options options;
  options.match_within_session = false;
  const double joined_m = step_error(options);
  EXPECT_EQ(num_links, 1);
  EXPECT_EQ(num_groups, 1);
  options.link_consecutive_submaps = false;
  const double apart_m = step_error(options);
  EXPECT_EQ(num_links, 0);
  EXPECT_EQ(num_groups, 2) << "nothing but GPS (none here) places the two submaps";
  std::printf("step across the submap boundary, error: joined %.3f m, not joined %.3f m\n", joined_m, apart_m);
  EXPECT_LT(joined_m, 0.3);
  EXPECT_GT(apart_m, 2.0);
  // A first keyframe without odometry (zero, as older recordings have it) is not taken for
  // a standstill.
  options.link_consecutive_submaps = true;
  submaps[1].keyframes.front().odometry = submap::Odometry();
  EXPECT_NEAR(step_error(options), apart_m, 1e-6);
  EXPECT_EQ(num_links, 0);
}

TEST_F(MergeCoreSimTest, StretchesASessionWhoseOdometerReadsLong) {
  // Session B as a frontend that took its odometer for 1 % longer than it is: every
  // submap's keyframes, landmarks and odometry scaled about its anchor (the images, and so
  // the keypoints, stay as they were). Its GPS still says how far it drove.
  constexpr double kStretch = 1.01;
  std::vector<submap::Submap> stretched;
  for (const submap::Submap* original : testing::SubmapsOf(*recording_, {kSessionB})) {
    submap::Submap submap = *original;
    for (submap::Keyframe& keyframe : submap.keyframes) {
      keyframe.anchor_from_vehicle.translation *= kStretch;
      keyframe.odometry.distance_m *= kStretch;
    }
    for (submap::Landmark& landmark : submap.landmarks) landmark.position_in_anchor *= kStretch;
    stretched.push_back(std::move(submap));
  }
  std::vector<const submap::Submap*> submaps = testing::SubmapsOf(*recording_, {kSessionA});
  for (const submap::Submap& submap : stretched) submaps.push_back(&submap);

  struct Outcome {
    double scale_ratio = 0.0;  // B's scale over A's
    testing::ErrorStats relative;
  };
  auto merge = [&](const MergeRequest& request, double session_scale_sigma) {
    MergeCore::Options options;
    options.session_scale_sigma = session_scale_sigma;
    absl::StatusOr<MergeResult> result = MergeCore(options).Merge(request);
    EXPECT_TRUE(result.ok()) << result.status();
    if (!result.ok()) return Outcome{};
    EXPECT_TRUE(result->summary.success) << result->summary.reason;
    const std::map<std::string, double>& scales = result->summary.session_scales;
    EXPECT_EQ(scales.size(), 2u);
    if (scales.size() != 2u) return Outcome{};
    return Outcome{scales.at(kSessionB) / scales.at(kSessionA),
                   Relative(*result, testing::AlignedPoses(*result), kSessionA, kSessionB, false)};
  };
  const Outcome as_recorded = merge(SessionsRequest({kSessionA, kSessionB}), 0.003);
  const Outcome estimated = merge(Request(submaps), 0.003);
  const Outcome held = merge(Request(submaps), 0.0);
  std::printf(
      "B's scale over A's: as recorded %.5f, stretched %.5f (expected %.5f)\n"
      "relative error B vs A: as recorded %s\n  stretched, scale estimated %s\n"
      "  stretched, held at 1 %s\n",
      as_recorded.scale_ratio, estimated.scale_ratio, as_recorded.scale_ratio / kStretch,
      as_recorded.relative.ToString().c_str(), estimated.relative.ToString().c_str(),
      held.relative.ToString().c_str());
  // The closures along the shared road find the stretch beside the drives' own scale errors
  // (measured: 0.99318 against 0.99312), and B then lies on A about as well as unstretched
  // (mean 2.5 cm against 2.5), where held scales bend B's chain of steps against A's (3.6 cm).
  EXPECT_NEAR(estimated.scale_ratio / as_recorded.scale_ratio, 1.0 / kStretch, 0.0005);
  EXPECT_DOUBLE_EQ(held.scale_ratio, 1.0) << "held at 1: both scales stay as uploaded";
  ASSERT_GE(estimated.relative.count, 60);
  EXPECT_LT(estimated.relative.mean_m, 1.1 * as_recorded.relative.mean_m);
  EXPECT_LT(estimated.relative.mean_m, 0.8 * held.relative.mean_m);
}

TEST_F(MergeCoreSimTest, FindsTheBodyPitchOfALoadedCar) {
  // Session B's body pitched nose up by 3 mrad against the road, as a load pitches it: each
  // keyframe's vehicle frame turned about its y axis and the camera's mounting turned back,
  // so that the camera, its images and the odometry stay as they were. The body then drives
  // along a direction 3 mrad below its x axis.
  constexpr double kPitchRad = 0.003;
  const geo::Rigid3d nose_up(Eigen::Quaterniond(Eigen::AngleAxisd(-kPitchRad, Eigen::Vector3d::UnitY())),
                             Eigen::Vector3d::Zero());
  std::vector<submap::Submap> pitched;
  for (const submap::Submap* original : testing::SubmapsOf(*recording_, {kSessionB})) {
    submap::Submap submap = *original;
    submap.calibration.camera_from_vehicle = submap.calibration.camera_from_vehicle * nose_up;
    for (submap::Keyframe& keyframe : submap.keyframes) {
      keyframe.anchor_from_vehicle = keyframe.anchor_from_vehicle * nose_up;
    }
    pitched.push_back(std::move(submap));
  }
  std::vector<const submap::Submap*> submaps = testing::SubmapsOf(*recording_, {kSessionA});
  for (const submap::Submap& submap : pitched) submaps.push_back(&submap);

  struct Outcome {
    double pitch_difference_rad = 0.0;  // B's body pitch less A's
    double mean_camera_error_rad = 0.0;  // of B's keyframes against the truth
  };
  auto merge = [&](double session_body_pitch_sigma_rad) {
    MergeCore::Options options;
    options.session_body_pitch_sigma_rad = session_body_pitch_sigma_rad;
    absl::StatusOr<MergeResult> result = MergeCore(options).Merge(Request(submaps));
    EXPECT_TRUE(result.ok()) << result.status();
    if (!result.ok()) return Outcome{};
    EXPECT_TRUE(result->summary.success) << result->summary.reason;
    const std::map<std::string, double>& pitches = result->summary.session_body_pitches_rad;
    EXPECT_EQ(pitches.size(), 2u);
    if (pitches.size() != 2u) return Outcome{};
    Outcome outcome{pitches.at(kSessionB) - pitches.at(kSessionA), 0.0};
    // The camera's orientation is the vehicle's turned by the same mounting in truth and
    // in the merge, so the body's error less the pitch is the camera's.
    int count = 0;
    for (const AlignedKeyframe& keyframe : result->keyframes) {
      if (keyframe.session_id != kSessionB) continue;
      const Eigen::Quaterniond merged = keyframe.tile_from_vehicle.rotation * nose_up.rotation.conjugate();
      outcome.mean_camera_error_rad += merged.angularDistance(truth_->at(keyframe.id).rotation);
      ++count;
    }
    EXPECT_GT(count, 100);
    outcome.mean_camera_error_rad /= std::max(count, 1);
    return outcome;
  };
  const Outcome estimated = merge(MergeCore::Options().session_body_pitch_sigma_rad);
  const Outcome held = merge(0.0);
  std::printf("B's body pitch less A's: %.2f mrad (true %.2f); B's camera orientation error: pitch "
              "estimated %.2f mrad, held level %.2f mrad\n",
              1e3 * estimated.pitch_difference_rad, 1e3 * kPitchRad, 1e3 * estimated.mean_camera_error_rad,
              1e3 * held.mean_camera_error_rad);
  EXPECT_NEAR(estimated.pitch_difference_rad, kPitchRad, 0.0005);
  EXPECT_EQ(held.pitch_difference_rad, 0.0);
  EXPECT_LT(estimated.mean_camera_error_rad, held.mean_camera_error_rad);
}

TEST_F(MergeCoreSimTest, CountsTheGroupsThatOnlyGpsPlaces) {
  const MergeRequest request = SessionsRequest({kSessionA, kSessionB});
  const MergeCore core(MergeCore::Options{});
  absl::StatusOr<LoopClosureSet> closures = core.FindLoopClosures(request);
  ASSERT_TRUE(closures.ok()) << closures.status();
  absl::StatusOr<MergeResult> joined = core.Optimize(request, *closures);
  ASSERT_TRUE(joined.ok()) << joined.status();
  EXPECT_EQ(joined->summary.num_joined_groups, 1);
  EXPECT_EQ(joined->summary.largest_group_keyframes, joined->summary.num_keyframes);
  EXPECT_EQ(joined->summary.nearest_group_gap_m, 0.0);
  ASSERT_EQ(joined->summary.num_submap_links, 2) << "each session's two submaps are joined by odometry";

  // Without the closures between the sessions, each session is a group of its own.
  LoopClosureSet within_sessions = *closures;
  std::map<std::string, std::string> session_of;
  for (const submap::Submap* submap : request.submaps) session_of[submap->submap_id] = submap->session_id;
  std::vector<LoopClosure>& kept = within_sessions.closures;
  kept.erase(std::remove_if(kept.begin(), kept.end(),
                            [&](const LoopClosure& closure) {
                              return session_of.at(closure.query.submap_id) !=
                                     session_of.at(closure.reference.submap_id);
                            }),
             kept.end());
  ASSERT_LT(within_sessions.closures.size(), closures->closures.size());
  absl::StatusOr<MergeResult> apart = core.Optimize(request, within_sessions);
  ASSERT_TRUE(apart.ok()) << apart.status();
  EXPECT_EQ(apart->summary.num_joined_groups, 2);
  int largest = 0;
  for (const std::string session : {kSessionA, kSessionB}) {
    int keyframes = 0;
    for (const AlignedKeyframe& keyframe : apart->keyframes) keyframes += keyframe.session_id == session ? 1 : 0;
    largest = std::max(largest, keyframes);
  }
  EXPECT_EQ(apart->summary.largest_group_keyframes, largest);
  // The two sessions drive one road: their groups lie metres apart, not the tens of metres
  // of roads that meet beyond the margin. Each keyframe of the smaller group is at least
  // as far from the other group as the nearest pair.
  EXPECT_GT(apart->summary.nearest_group_gap_m, 0.0);
  EXPECT_LT(apart->summary.nearest_group_gap_m, 8.0);
  double nearest_m = std::numeric_limits<double>::infinity();
  for (const AlignedKeyframe& a : apart->keyframes) {
    for (const AlignedKeyframe& b : apart->keyframes) {
      if (a.session_id == b.session_id) continue;
      nearest_m = std::min(nearest_m, (a.tile_from_vehicle.translation - b.tile_from_vehicle.translation).head<2>().norm());
    }
  }
  EXPECT_NEAR(apart->summary.nearest_group_gap_m, nearest_m, 1e-9);
}

// With every candidate tried (many closures per submap pair) and at the default spacing (a
// dozen along the shared road).
TEST_F(MergeCoreSimTest, RejectsInjectedWrongClosures) {
  for (const double spacing_m : {0.0, MergeCore::Options().min_closure_spacing_m}) {
    SCOPED_TRACE(absl::StrCat("min_closure_spacing_m ", spacing_m));
    const MergeRequest request = SessionsRequest({kSessionA, kSessionB});
    MergeCore::Options options;
    options.min_closure_spacing_m = spacing_m;
    const MergeCore core(options);
    absl::StatusOr<LoopClosureSet> clean = core.FindLoopClosures(request);
    ASSERT_TRUE(clean.ok()) << clean.status();
    ASSERT_GE(clean->closures.size(), spacing_m == 0.0 ? 40u : 10u);

    // Every fifth closure (20 %) made wrong: half at a random pose (up to 10 m away, any
    // heading), half aliased (moved 1.5-4 m along the road); their landmark pairs scrambled.
    LoopClosureSet corrupted = *clean;
    std::mt19937 random(7);
    std::uniform_real_distribution<double> unit(0.0, 1.0);
    std::set<size_t> wrong;
    std::map<std::string, const submap::Submap*> by_id;
    for (const submap::Submap* submap : request.submaps) by_id[submap->submap_id] = submap;
    for (size_t c = 0; c < corrupted.closures.size(); c += 5) {
      LoopClosure& closure = corrupted.closures[c];
      wrong.insert(c);
      if ((c / 5) % 2 == 0) {
        const double yaw = M_PI * (2.0 * unit(random) - 1.0);
        closure.reference_from_query = geo::Rigid3d(
            Eigen::Quaterniond(Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ())),
            Eigen::Vector3d(
                20.0 * unit(random) - 10.0, 20.0 * unit(random) - 10.0, 2.0 * unit(random) - 1.0));
      } else {
        const double shift_m = (1.5 + 2.5 * unit(random)) * (unit(random) < 0.5 ? -1.0 : 1.0);
        closure.reference_from_query =
            closure.reference_from_query *
            geo::Rigid3d(Eigen::Quaterniond::Identity(), Eigen::Vector3d(shift_m, 0, 0));
      }
      const size_t num_query = by_id.at(closure.query.submap_id)->landmarks.size();
      const size_t num_reference = by_id.at(closure.reference.submap_id)->landmarks.size();
      for (auto& [query_landmark, reference_landmark] : closure.landmark_pairs) {
        query_landmark = static_cast<uint32_t>(random() % num_query);
        reference_landmark = static_cast<uint32_t>(random() % num_reference);
      }
    }

    absl::StatusOr<MergeResult> reference_result = core.Optimize(request, *clean);
    absl::StatusOr<MergeResult> result = core.Optimize(request, corrupted);
    ASSERT_TRUE(reference_result.ok()) << reference_result.status();
    ASSERT_TRUE(result.ok()) << result.status();
    std::printf("%s\n", result->summary.BriefReport().c_str());
    ASSERT_TRUE(result->summary.success) << result->summary.reason;

    int wrong_accepted = 0;
    int right_accepted = 0;
    int right_accepted_clean = 0;
    for (size_t c = 0; c < corrupted.closures.size(); ++c) {
      const bool accepted = result->closure_status[c] == ClosureStatus::kAccepted;
      if (wrong.count(c) != 0) {
        wrong_accepted += accepted ? 1 : 0;
      } else {
        right_accepted += accepted ? 1 : 0;
        right_accepted_clean +=
            reference_result->closure_status[c] == ClosureStatus::kAccepted ? 1 : 0;
      }
    }
    std::printf(
        "wrong closures: %zu injected, %d accepted; right closures accepted: %d (clean run: %d)\n",
        wrong.size(),
        wrong_accepted,
        right_accepted,
        right_accepted_clean);
    EXPECT_EQ(wrong_accepted, 0);
    EXPECT_GE(right_accepted, 0.9 * right_accepted_clean);

    // The map holds: the same accuracy as without the wrong closures.
    const testing::ErrorStats clean_error = Relative(
        *reference_result, testing::AlignedPoses(*reference_result), kSessionA, kSessionB, false);
    const testing::ErrorStats error =
        Relative(*result, testing::AlignedPoses(*result), kSessionA, kSessionB, false);
    const testing::ErrorStats well_observed =
        Relative(*result, testing::AlignedPoses(*result), kSessionA, kSessionB, true);
    std::printf("relative error: clean %s\n  with wrong closures %s\n  well observed %s\n",
                clean_error.ToString().c_str(),
                error.ToString().c_str(),
                well_observed.ToString().c_str());
    EXPECT_LT(well_observed.mean_m, 0.025);
    EXPECT_LT(error.mean_m, clean_error.mean_m + 0.005);
    double largest_move_m = 0.0;
    for (const AlignedKeyframe& keyframe : result->keyframes) {
      const AlignedKeyframe* clean_keyframe = reference_result->Find(keyframe.id);
      ASSERT_NE(clean_keyframe, nullptr);
      largest_move_m = std::max(
          largest_move_m,
          (keyframe.tile_from_vehicle.translation - clean_keyframe->tile_from_vehicle.translation)
              .norm());
    }
    std::printf("largest keyframe move against the clean run: %.4f m\n", largest_move_m);
    EXPECT_LT(largest_move_m, 0.05);
  }
}

TEST_F(MergeCoreSimTest, AbsoluteErrorIsNoWorseThanGpsAveraging) {
  const MergeResult& result = AllSessions();
  ASSERT_TRUE(result.summary.success) << result.summary.reason;
  std::printf("%s\n", result.summary.BriefReport().c_str());
  const double sigma_bias_m = MergeCore::Options{}.gps_bias_sigma_m;

  // Per merged keyframe: the sessions that drove there (a keyframe within 5 m and 45 deg,
  // truth), their GPS error around there (mean over their fixes within 20 m), and the
  // averaging of those.
  struct Sample {
    Eigen::Vector3d position;
    Eigen::Quaterniond rotation;
    std::string session;
    Eigen::Vector2d gps_error = Eigen::Vector2d::Zero();
  };
  std::vector<Sample> samples;
  std::map<std::string, const submap::Submap*> by_id;
  for (const submap::Submap& submap : recording_->submaps) by_id[submap.submap_id] = &submap;
  for (const AlignedKeyframe& keyframe : result.keyframes) {
    const geo::Rigid3d& truth = truth_->at(keyframe.id);
    const submap::Keyframe& data =
        by_id.at(keyframe.id.submap_id)->keyframes[keyframe.id.keyframe_index];
    ASSERT_TRUE(data.gps.has_value());
    const Eigen::Vector3d fix =
        frame_->ToTile({data.gps->latitude_deg, data.gps->longitude_deg, data.gps->altitude_m});
    samples.push_back({truth.translation,
                       truth.rotation,
                       keyframe.session_id,
                       (fix - truth.translation).head<2>()});
  }
  std::vector<double> merged_errors;
  std::vector<double> initial_errors;
  double realized_sum_m = 0.0;
  double bound_sum_m = 0.0;
  double sessions_sum = 0.0;
  for (size_t i = 0; i < result.keyframes.size(); ++i) {
    const AlignedKeyframe& keyframe = result.keyframes[i];
    std::map<std::string, std::pair<Eigen::Vector2d, int>> near;  // session -> GPS error sum, count
    std::set<std::string> seen;
    for (const Sample& other : samples) {
      const double distance_m = (other.position - samples[i].position).norm();
      if (distance_m > 20.0 || other.rotation.angularDistance(samples[i].rotation) > M_PI / 4)
        continue;
      auto& entry = near[other.session];
      if (entry.second == 0) entry.first.setZero();
      entry.first += other.gps_error;
      ++entry.second;
      if (distance_m <= 5.0) seen.insert(other.session);
    }
    Eigen::Vector2d average = Eigen::Vector2d::Zero();
    for (const std::string& session : seen) average += near[session].first / near[session].second;
    average /= static_cast<double>(seen.size());
    realized_sum_m += average.norm();
    bound_sum_m +=
        std::sqrt(M_PI / 2.0) * sigma_bias_m / std::sqrt(static_cast<double>(seen.size()));
    sessions_sum += seen.size();
    merged_errors.push_back(
        (keyframe.tile_from_vehicle.translation - samples[i].position).head<2>().norm());
    initial_errors.push_back(
        (keyframe.initial_tile_from_vehicle.translation - samples[i].position).head<2>().norm());
  }
  const double n = static_cast<double>(result.keyframes.size());
  const testing::ErrorStats merged = testing::Stats(merged_errors);
  const testing::ErrorStats initial = testing::Stats(initial_errors);
  const double realized_m = realized_sum_m / n;
  const double bound_m = bound_sum_m / n;
  std::printf(
      "absolute horizontal error: frontend %s\n  merged %s\n  GPS averaging of the sessions there: "
      "realized %.3f m, "
      "expected sqrt(pi/2) sigma/sqrt(n) %.3f m (mean n %.2f sessions)\n",
      initial.ToString().c_str(),
      merged.ToString().c_str(),
      realized_m,
      bound_m,
      sessions_sum / n);
  EXPECT_LT(merged.mean_m, initial.mean_m);
  EXPECT_LE(merged.mean_m, 1.1 * realized_m + 0.05);
}

TEST_F(MergeCoreSimTest, SameInputGivesTheSameOutput) {
  MergeRequest request = SessionsRequest({kSessionA, kSessionB, "s266-0"});
  const MergeCore core(MergeCore::Options{});
  absl::StatusOr<MergeResult> first = core.Merge(request);
  std::reverse(request.submaps.begin(), request.submaps.end());  // order must not matter
  absl::StatusOr<MergeResult> second = core.Merge(request);
  ASSERT_TRUE(first.ok()) << first.status();
  ASSERT_TRUE(second.ok()) << second.status();
  ASSERT_EQ(first->keyframes.size(), second->keyframes.size());
  for (size_t k = 0; k < first->keyframes.size(); ++k) {
    const AlignedKeyframe& a = first->keyframes[k];
    const AlignedKeyframe& b = second->keyframes[k];
    ASSERT_EQ(a.id, b.id);
    EXPECT_EQ(a.tile_from_vehicle.translation, b.tile_from_vehicle.translation) << a.id.ToString();
    EXPECT_EQ(a.tile_from_vehicle.rotation.coeffs(), b.tile_from_vehicle.rotation.coeffs())
        << a.id.ToString();
  }
  EXPECT_EQ(first->closure_status, second->closure_status);
  EXPECT_EQ(first->summary.num_closures_accepted, second->summary.num_closures_accepted);
  EXPECT_EQ(first->summary.num_landmarks_merged, second->summary.num_landmarks_merged);
  EXPECT_EQ(first->summary.bundle_final_cost, second->summary.bundle_final_cost);
}

// SuiteSparse's solves, as large tiles get them, ordered by nested dissection: the same
// solution as with Ceres's default ordering, and the same output for the same input.
TEST_F(MergeCoreSimTest, NestedDissectionSolvesAsTheDefaultOrdering) {
  MergeRequest request = SessionsRequest({kSessionA, kSessionB, "s266-0"});
  MergeCore::Options options;
  options.suite_sparse_min_keyframes = 1;
  const MergeCore nested(options);
  options.nested_dissection = false;
  const MergeCore minimum_degree(options);
  absl::StatusOr<MergeResult> first = nested.Merge(request);
  absl::StatusOr<MergeResult> baseline = minimum_degree.Merge(request);
  std::reverse(request.submaps.begin(), request.submaps.end());
  absl::StatusOr<MergeResult> second = nested.Merge(request);
  ASSERT_TRUE(first.ok()) << first.status();
  ASSERT_TRUE(baseline.ok()) << baseline.status();
  ASSERT_TRUE(second.ok()) << second.status();
  ASSERT_TRUE(first->summary.success) << first->summary.reason;
  ASSERT_TRUE(baseline->summary.success) << baseline->summary.reason;
  ASSERT_GT(first->summary.num_closures_accepted, 0);
  EXPECT_EQ(first->closure_status, baseline->closure_status);
  ASSERT_EQ(first->keyframes.size(), baseline->keyframes.size());
  ASSERT_EQ(first->keyframes.size(), second->keyframes.size());
  double max_difference_m = 0.0;
  for (size_t k = 0; k < first->keyframes.size(); ++k) {
    const AlignedKeyframe& a = first->keyframes[k];
    ASSERT_EQ(a.id, baseline->keyframes[k].id);
    max_difference_m = std::max(
        max_difference_m, (a.tile_from_vehicle.translation - baseline->keyframes[k].tile_from_vehicle.translation).norm());
    EXPECT_EQ(a.tile_from_vehicle.translation, second->keyframes[k].tile_from_vehicle.translation) << a.id.ToString();
    EXPECT_EQ(a.tile_from_vehicle.rotation.coeffs(), second->keyframes[k].tile_from_vehicle.rotation.coeffs())
        << a.id.ToString();
  }
  EXPECT_LT(max_difference_m, 1e-4);
  EXPECT_NEAR(first->summary.bundle_final_cost, baseline->summary.bundle_final_cost,
              1e-3 * baseline->summary.bundle_final_cost);
}

TEST_F(MergeCoreSimTest, WarmStartsFromThePreviousSolution) {
  const MergeCore core(MergeCore::Options{});
  absl::StatusOr<MergeResult> previous = core.Merge(SessionsRequest({kSessionA, kSessionB}));
  ASSERT_TRUE(previous.ok()) << previous.status();
  // A new session arrives: the tile is merged again, starting from the last solution.
  MergeRequest request = SessionsRequest({kSessionA, kSessionB, "s266-0"});
  request.previous = previous->GlobalPoses();
  absl::StatusOr<MergeResult> warm = core.Merge(request);
  ASSERT_TRUE(warm.ok()) << warm.status();
  std::printf("%s\n", warm->summary.BriefReport().c_str());
  ASSERT_TRUE(warm->summary.success) << warm->summary.reason;
  EXPECT_EQ(warm->summary.num_keyframes_warm_started, static_cast<int>(previous->keyframes.size()));
  for (const AlignedKeyframe& keyframe : warm->keyframes) {
    if (keyframe.session_id == "s266-0") continue;
    // Started where the previous solution left it.
    const AlignedKeyframe* last = previous->Find(keyframe.id);
    ASSERT_NE(last, nullptr);
    EXPECT_LT((keyframe.initial_tile_from_vehicle.translation - last->tile_from_vehicle.translation)
                  .norm(),
              1e-6);
  }
  for (const char* session : {kSessionB, "s266-0"}) {
    const testing::ErrorStats error =
        Relative(*warm, testing::AlignedPoses(*warm), kSessionA, session, true);
    std::printf(
        "warm start, %s vs %s well observed: %s\n", session, kSessionA, error.ToString().c_str());
    EXPECT_LT(error.mean_m, 0.025);
  }
}

TEST_F(MergeCoreSimTest, IncrementalMergeHoldsThePreviousSolution) {
  const MergeCore cold(MergeCore::Options{});
  absl::StatusOr<MergeResult> previous = cold.Merge(SessionsRequest({kSessionA, kSessionB}));
  ASSERT_TRUE(previous.ok()) << previous.status();
  MergeCore::Options options;
  options.hold_warm_started = true;
  MergeRequest request = SessionsRequest({kSessionA, kSessionB, "s266-0"});
  request.previous = previous->GlobalPoses();
  absl::StatusOr<MergeResult> incremental = MergeCore(options).Merge(request);
  ASSERT_TRUE(incremental.ok()) << incremental.status();
  std::printf("%s\n", incremental->summary.BriefReport().c_str());
  ASSERT_TRUE(incremental->summary.success) << incremental->summary.reason;
  int num_held = 0;
  for (const AlignedKeyframe& keyframe : incremental->keyframes) {
    if (keyframe.session_id == "s266-0") continue;
    ++num_held;
    EXPECT_EQ(keyframe.tile_from_vehicle.translation,
              keyframe.initial_tile_from_vehicle.translation);
  }
  EXPECT_EQ(num_held, static_cast<int>(previous->keyframes.size()));
  const testing::ErrorStats error =
      Relative(*incremental, testing::AlignedPoses(*incremental), kSessionA, "s266-0", true);
  std::printf("incremental, s266-0 vs %s well observed: %s\n", kSessionA, error.ToString().c_str());
  EXPECT_LT(error.mean_m, 0.025);
}

TEST_F(MergeCoreSimTest, LeavesOutKeyframesOutsideTheRegion) {
  MergeRequest request = SessionsRequest({kSessionA, kSessionB});
  // A 200 m square around the middle of session A's drive.
  Eigen::Vector3d center = Eigen::Vector3d::Zero();
  int count = 0;
  for (const auto& [id, pose] : *truth_) {
    if (id.submap_id.rfind(std::string(kSessionA) + ":", 0) != 0) continue;
    center += pose.translation;
    ++count;
  }
  center /= count;
  const geo::Wgs84 south_west = frame_->ToWgs84(center - Eigen::Vector3d(100.0, 100.0, 0.0));
  const geo::Wgs84 north_east = frame_->ToWgs84(center + Eigen::Vector3d(100.0, 100.0, 0.0));
  const geo::LonLatBox region{south_west.longitude_deg,
                              south_west.latitude_deg,
                              north_east.longitude_deg,
                              north_east.latitude_deg};
  request.region = region;
  absl::StatusOr<MergeResult> result = MergeCore(MergeCore::Options{}).Merge(request);
  ASSERT_TRUE(result.ok()) << result.status();
  std::printf("region: %d keyframes merged, %d outside\n",
              result->summary.num_keyframes,
              result->summary.num_keyframes_outside_region);
  EXPECT_GT(result->summary.num_keyframes_outside_region, 0);
  EXPECT_GT(result->summary.num_keyframes, 0);
  EXPECT_GT(result->summary.num_closures_accepted, 0);
  for (const AlignedKeyframe& keyframe : result->keyframes) {
    const geo::Wgs84 rough = frame_->ToWgs84(keyframe.initial_tile_from_vehicle.translation);
    EXPECT_GE(rough.longitude_deg, region.min_longitude_deg);
    EXPECT_LE(rough.longitude_deg, region.max_longitude_deg);
    EXPECT_GE(rough.latitude_deg, region.min_latitude_deg);
    EXPECT_LE(rough.latitude_deg, region.max_latitude_deg);
  }
}

TEST(MergeCore, RejectsInvalidOptions) {
  MergeCore::Options options;
  EXPECT_TRUE(options.Validate().ok());
  options.keypoint_sigma_px = 0.0;
  EXPECT_FALSE(options.Validate().ok());
  options = MergeCore::Options();
  options.min_pnp_inliers = 3;
  EXPECT_FALSE(options.Validate().ok());
  options = MergeCore::Options();
  options.max_opposite_candidates_per_keyframe = -1;
  EXPECT_FALSE(options.Validate().ok());
  options = MergeCore::Options();
  options.link_max_distance_disagreement_m = NAN;
  EXPECT_FALSE(options.Validate().ok());
  options = MergeCore::Options();
  options.opposite_candidate_ahead_m = -1.0;
  EXPECT_FALSE(options.Validate().ok());
  options = MergeCore::Options();
  options.session_scale_sigma = -0.001;
  EXPECT_NE(options.Validate().message().find("session_scale_sigma"), std::string::npos);
  options = MergeCore::Options();
  options.session_body_pitch_sigma_rad = 0.5;
  EXPECT_NE(options.Validate().message().find("session_body_pitch_sigma_rad"), std::string::npos);
  options = MergeCore::Options();
  options.later_rounds_function_tolerance = 0.0;
  EXPECT_NE(options.Validate().message().find("later_rounds_function_tolerance"), std::string::npos);
  options = MergeCore::Options();
  options.matching.max_ratio = 1.5;
  const absl::Status status = options.Validate();
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(status.message().find("matching.max_ratio"), std::string::npos) << status;
  // Merge refuses to run with them.
  EXPECT_FALSE(MergeCore(options).Merge(MergeRequest()).ok());
}

TEST(MergeCore, RejectsInvalidRequests) {
  const MergeCore core(MergeCore::Options{});
  MergeRequest request;
  request.frame_origin = {47.14, 9.52, 0.0};
  request.submaps.push_back(nullptr);
  absl::StatusOr<MergeResult> result = core.Merge(request);
  EXPECT_EQ(result.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(result.status().message().find("submaps[0]"), std::string::npos) << result.status();

  request.frame_origin = {147.14, 9.52, 0.0};
  request.submaps.clear();
  EXPECT_EQ(core.Merge(request).status().code(), absl::StatusCode::kInvalidArgument);
}

TEST(MergeCore, RejectsSubmapsGivenTwice) {
  submap::RandomSubmapOptions random_options;
  const submap::Submap submap = submap::RandomSubmap(random_options);
  MergeRequest request;
  request.frame_origin = {47.14, 9.52, 0.0};
  request.submaps = {&submap, &submap};
  absl::StatusOr<MergeResult> result = MergeCore(MergeCore::Options{}).Merge(request);
  EXPECT_EQ(result.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(result.status().message().find("given twice"), std::string::npos) << result.status();
}

TEST(MergeCore, MergesSubmapsWithoutGps) {
  // Random (not simulated) content: nothing to register, but the merge must hold together.
  std::vector<submap::Submap> submaps;
  for (int i = 0; i < 2; ++i) {
    submap::RandomSubmapOptions random_options;
    random_options.seed = 10 + i;
    random_options.session_id = absl::StrCat("session-", i);
    random_options.length_m = 100.0;
    submaps.push_back(submap::RandomSubmap(random_options));
    for (submap::Keyframe& keyframe : submaps.back().keyframes) keyframe.gps.reset();
  }
  MergeRequest request;
  request.frame_origin = {47.14, 9.52, 455.0};
  for (const submap::Submap& submap : submaps) request.submaps.push_back(&submap);
  absl::StatusOr<MergeResult> result = MergeCore(MergeCore::Options{}).Merge(request);
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_TRUE(result->summary.success) << result->summary.reason;
  ASSERT_EQ(result->keyframes.size(), submaps[0].keyframes.size() + submaps[1].keyframes.size());
  for (const AlignedKeyframe& keyframe : result->keyframes) {
    EXPECT_TRUE(keyframe.tile_from_vehicle.translation.allFinite());
    // Without GPS and without closures a submap stays about where its anchor puts it.
    EXPECT_LT(
        (keyframe.tile_from_vehicle.translation - keyframe.initial_tile_from_vehicle.translation)
            .norm(),
        1.0);
  }
}

TEST(MergeCore, MergesNothingToNothing) {
  MergeRequest request;
  request.frame_origin = {47.14, 9.52, 0.0};
  absl::StatusOr<MergeResult> result = MergeCore(MergeCore::Options{}).Merge(request);
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_TRUE(result->keyframes.empty());
  EXPECT_EQ(result->summary.num_keyframes, 0);
}

}  // namespace
}  // namespace semedge::merge
