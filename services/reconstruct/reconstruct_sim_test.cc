// The reconstruct core end to end on drives recorded with the vehicle simulator in the built-in
// town, with the true keyframe poses: edges against the world's ground truth
// (tools/eval/metrics), dash separation, speed, and the seam between two processing tiles.

#include <sys/resource.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <limits>
#include <filesystem>

#include <gtest/gtest.h>

#include "absl/strings/str_cat.h"
#include "clients/vehicle_sim/app/world_spec.h"
#include "services/merge/merge_test_util.h"
#include "services/merge/tile_frame.h"
#include "services/reconstruct/reconstruct_core.h"
#include "services/reconstruct/reconstruct_sim_util.h"
#include "tools/eval/metrics/coverage.h"
#include "tools/eval/metrics/dash_recall.h"
#include "tools/eval/metrics/edge.h"
#include "tools/eval/metrics/edge_accuracy.h"

namespace semedge::reconstruct {
namespace {

namespace fs = std::filesystem;

// Drives of the built-in town (world seed 1) that share roads (services/merge/merge_core_test.cc
// picked them): two sessions of 0.6 km per recorder seed.
constexpr uint64_t kRecorderSeeds[] = {28, 266};
constexpr double kKmPerSession = 0.6;

class ReconstructSimTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    absl::StatusOr<vehicle_sim::World> world = vehicle_sim::BuildWorld(vehicle_sim::WorldSpec{});
    ASSERT_TRUE(world.ok()) << world.status();
    world_ = new vehicle_sim::World(std::move(*world));
    root_ = new fs::path(fs::temp_directory_path() / absl::StrCat("semedge-reconstruct-", getpid()));
    recording_ = new merge::testing::Recording();
    for (uint64_t seed : kRecorderSeeds) {
      absl::StatusOr<merge::testing::Recording> recorded = merge::testing::RecordSessions(
          *world_, seed, 2, kKmPerSession, (*root_ / absl::StrCat("seed", seed)).string());
      ASSERT_TRUE(recorded.ok()) << recorded.status();
      merge::testing::Append(std::move(*recorded), recording_);
    }
    const vehicle_sim::GeodeticPoint origin = world_->frame().origin();
    tile_ = new geo::TileKey(geo::TileContaining(origin.longitude_deg, origin.latitude_deg, geo::kProcessingZoom));
  }

  static void TearDownTestSuite() {
    if (root_ != nullptr) fs::remove_all(*root_);
    delete tile_;
    delete recording_;
    delete root_;
    delete world_;
  }

  void SetUp() override { ASSERT_NE(tile_, nullptr) << "no recording"; }

  static ReconstructRequest Request(const merge::TileFrame& frame) {
    ReconstructRequest request;
    request.frame_origin = frame.origin();
    request.submaps = merge::testing::SubmapsOf(*recording_);
    request.tile_from_vehicle = merge::testing::TruthInTile(*recording_, *world_, frame);
    return request;
  }

  static vehicle_sim::World* world_;
  static fs::path* root_;
  static merge::testing::Recording* recording_;
  static geo::TileKey* tile_;
};

vehicle_sim::World* ReconstructSimTest::world_ = nullptr;
fs::path* ReconstructSimTest::root_ = nullptr;
merge::testing::Recording* ReconstructSimTest::recording_ = nullptr;
geo::TileKey* ReconstructSimTest::tile_ = nullptr;

TEST_F(ReconstructSimTest, EdgesMatchGroundTruthWithTruePoses) {
  const merge::TileFrame frame = merge::TileFrame::ForTile(*tile_);
  const ReconstructRequest request = Request(frame);
  absl::StatusOr<ReconstructResult> result = ReconstructCore(ReconstructCore::Options()).Reconstruct(request);
  ASSERT_TRUE(result.ok()) << result.status();
  const ReconstructSummary& summary = result->summary;
  std::printf("%s\n", summary.BriefReport().c_str());
  const double ms_per_keyframe = 1e3 * summary.total_seconds / summary.num_keyframes;
  struct rusage usage;
  getrusage(RUSAGE_SELF, &usage);
  std::printf("ms per keyframe %.2f, grid %.1f MB, peak RSS of the test %.0f MB\n", ms_per_keyframe,
              summary.grid_bytes / 1048576.0, usage.ru_maxrss / 1024.0);

  const testing::GroundTruthInTile truth = testing::GroundTruth(*world_, frame);
  absl::StatusOr<eval::Coverage> seen = testing::SeenCoverage(request.tile_from_vehicle);
  ASSERT_TRUE(seen.ok()) << seen.status();
  absl::StatusOr<eval::EdgeAccuracy> accuracy =
      eval::EvaluateEdges(truth.edges, testing::ToEval(result->edges), *seen, eval::EdgeEvalOptions());
  ASSERT_TRUE(accuracy.ok()) << accuracy.status();
  std::printf("%s\n", accuracy->BriefReport().c_str());
  absl::StatusOr<eval::DashRecall> found =
      eval::DashesFound(truth.dashes, testing::ToEval(result->edges), *seen, eval::DashRecallOptions());
  ASSERT_TRUE(found.ok()) << found.status();
  const eval::DashRecall& dashes = *found;
  const eval::ClassAccuracy& all = accuracy->all();
  std::printf("F1@0.05 %.3f F1@0.1 %.3f F1@0.2 %.3f mean %.4f m p95 %.4f m vertical %.4f m; dashes %d of %d separate "
              "(%d merged, %d missed)\n",
              all.f1[0], all.f1[1], all.f1[2], all.mean_m, all.p95_m, all.mean_vertical_m, dashes.separate,
              dashes.seen, dashes.merged, dashes.missed);
  ASSERT_GT(dashes.seen, 20);
  const double dash_recall = dashes.recall();
  // Honest thresholds with margin below what the core reaches (see the report printed above).
  EXPECT_GT(all.f1[1], 0.62);
  EXPECT_GT(all.f1[2], 0.75);
  EXPECT_LT(all.median_m, 0.03);
  EXPECT_LT(all.mean_m, 0.09);
  EXPECT_LT(all.mean_vertical_m, 0.04);
  EXPECT_GT(dash_recall, 0.75);
  EXPECT_LT(ms_per_keyframe, 40.0);  // a loose bound: the machine is shared
}

// Two neighbouring processing tiles, each reconstructed in its own frame and clipped to its
// core: their edges meet at the seam, the small outlines across it come whole from one of
// them, and nothing is emitted by both.
TEST_F(ReconstructSimTest, NeighbouringTilesMeetAtTheSeam) {
  const merge::TileFrame frame_a = merge::TileFrame::ForTile(*tile_);
  const vehicle_sim::GeodeticPoint origin = world_->frame().origin();
  // The neighbour on the side of the town's centre, so that the seam runs through the town.
  geo::TileKey neighbour = *tile_;
  neighbour.x += origin.longitude_deg > frame_a.origin().longitude_deg ? 1 : -1;
  const merge::TileFrame frame_b = merge::TileFrame::ForTile(neighbour);
  const geo::LonLatBox box_a = geo::TileBounds(*tile_);
  const geo::LonLatBox box_b = geo::TileBounds(neighbour);
  const double seam_deg = neighbour.x > tile_->x ? box_a.max_longitude_deg : box_a.min_longitude_deg;

  ReconstructRequest request_a = Request(frame_a);
  request_a.core = box_a;
  ReconstructRequest request_b = Request(frame_b);
  request_b.core = box_b;
  const ReconstructCore core{ReconstructCore::Options()};
  absl::StatusOr<ReconstructResult> a = core.Reconstruct(request_a);
  absl::StatusOr<ReconstructResult> b = core.Reconstruct(request_b);
  ASSERT_TRUE(a.ok()) << a.status();
  ASSERT_TRUE(b.ok()) << b.status();

  // Both in tile A's frame; ends on the seam (within 1 mm of its longitude) per class.
  const double metres_per_deg = 111320.0 * std::cos(origin.latitude_deg * M_PI / 180.0);
  struct End {
    submap::SemanticClass semantic_class;
    Eigen::Vector3d point;
  };
  // Closed outlines that reach across the seam, by their centre in tile A's frame.
  std::vector<Eigen::Vector3d> whole_a;
  std::vector<Eigen::Vector3d> whole_b;
  const double overhang_deg = ReconstructCore::Options().whole_outline_radius_m / metres_per_deg;
  auto seam_ends = [&](const ReconstructResult& result, const merge::TileFrame& frame, const geo::LonLatBox& box,
                       std::vector<End>* ends, std::vector<Eigen::Vector3d>* whole) {
    for (const ReconstructedEdge& edge : result.edges) {
      Eigen::Vector3d centre = Eigen::Vector3d::Zero();
      bool across = false;
      for (const Eigen::Vector3d& p : edge.points_in_tile) {
        const geo::Wgs84 g = frame.ToWgs84(p);
        centre += frame_a.ToTile(g);
        // Nothing outside the tile's own core but small outlines, by their radius at most.
        const double slack = edge.closed ? overhang_deg : 1e-9;
        EXPECT_GE(g.longitude_deg, box.min_longitude_deg - slack);
        EXPECT_LE(g.longitude_deg, box.max_longitude_deg + slack);
        across |= g.longitude_deg < box.min_longitude_deg || g.longitude_deg > box.max_longitude_deg;
      }
      if (across) whole->push_back(centre / static_cast<double>(edge.points_in_tile.size()));
      if (edge.closed) continue;
      for (const Eigen::Vector3d* p : {&edge.points_in_tile.front(), &edge.points_in_tile.back()}) {
        const geo::Wgs84 g = frame.ToWgs84(*p);
        if (std::abs(g.longitude_deg - seam_deg) * metres_per_deg < 1e-3) {
          ends->push_back({edge.semantic_class, frame_a.ToTile(g)});
        }
      }
    }
  };
  std::vector<End> ends_a;
  std::vector<End> ends_b;
  seam_ends(*a, frame_a, box_a, &ends_a, &whole_a);
  seam_ends(*b, frame_b, box_b, &ends_b, &whole_b);
  // The outlines across the seam come from one tile each, never from both.
  for (const Eigen::Vector3d& centre : whole_a) {
    for (const Eigen::Vector3d& other : whole_b) EXPECT_GT((other - centre).head<2>().norm(), 0.5) << centre.transpose();
  }
  std::printf("seam: %zu small outlines across it kept whole by A, %zu by B\n", whole_a.size(), whole_b.size());
  EXPECT_GT(whole_a.size() + whole_b.size(), 0u);
  auto matched = [](const std::vector<End>& from, const std::vector<End>& to, double* worst) {
    int count = 0;
    *worst = 0.0;
    for (const End& end : from) {
      double nearest = std::numeric_limits<double>::infinity();
      for (const End& other : to) {
        if (other.semantic_class == end.semantic_class) nearest = std::min(nearest, (other.point - end.point).norm());
      }
      if (nearest <= 0.05) ++count;
      if (nearest < 0.5) *worst = std::max(*worst, nearest);
    }
    return count;
  };
  double worst_a = 0.0;
  double worst_b = 0.0;
  const int matched_a = matched(ends_a, ends_b, &worst_a);
  const int matched_b = matched(ends_b, ends_a, &worst_b);
  std::printf("seam: %zu ends in A (%d within 5 cm of one in B), %zu in B (%d); worst pair below 0.5 m %.3f / %.3f m\n",
              ends_a.size(), matched_a, ends_b.size(), matched_b, worst_a, worst_b);
  // The long edges across the seam (solid lines, road edges) end on it; the dashes stay whole.
  ASSERT_GE(ends_a.size(), 4u);
  EXPECT_GE(matched_a, 0.7 * ends_a.size());
  EXPECT_GE(matched_b, 0.7 * ends_b.size());
}

}  // namespace
}  // namespace semedge::reconstruct
