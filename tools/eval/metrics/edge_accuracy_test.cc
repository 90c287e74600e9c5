#include "tools/eval/metrics/edge_accuracy.h"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <map>
#include <random>

#include <gtest/gtest.h>

namespace semedge::eval {
namespace {

constexpr double kDegToRad = M_PI / 180.0;

Edge Line(const std::string& edge_class, const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return Edge{edge_class, false, {a, b}, 1};
}

EdgeAccuracy Evaluate(const std::vector<Edge>& gt,
                      const std::vector<Edge>& rec,
                      const Coverage& coverage = Coverage::Everywhere(),
                      const EdgeEvalOptions& options = EdgeEvalOptions()) {
  absl::StatusOr<EdgeAccuracy> accuracy = EvaluateEdges(gt, rec, coverage, options);
  EXPECT_TRUE(accuracy.ok()) << accuracy.status();
  return accuracy.ok() ? *std::move(accuracy) : EdgeAccuracy();
}

// Thresholds are {0.05, 0.1, 0.2, 0.5}: index 1 is 0.1 m, index 2 is 0.2 m.
TEST(EdgeAccuracy, IdenticalEdgesArePerfect) {
  const std::vector<Edge> gt = {
      Line("lane_marking", {0, 0, 0}, {100, 0, 0}),
      Edge{"curb", true, {{0, 10, 0}, {20, 10, 0.5}, {20, 30, 1.0}}, 1},
  };
  const EdgeAccuracy accuracy = Evaluate(gt, gt);
  ASSERT_EQ(accuracy.classes.size(), 3u);
  for (const auto& [name, result] : accuracy.classes) {
    for (size_t k = 0; k < accuracy.thresholds_m.size(); ++k) {
      EXPECT_DOUBLE_EQ(result.precision[k], 1.0) << name;
      EXPECT_DOUBLE_EQ(result.recall[k], 1.0) << name;
      EXPECT_DOUBLE_EQ(result.f1[k], 1.0) << name;
    }
    EXPECT_NEAR(result.mean_m, 0.0, 1e-9) << name;
    EXPECT_NEAR(result.p95_m, 0.0, 1e-9) << name;
    EXPECT_NEAR(result.mean_vertical_m, 0.0, 1e-9) << name;
    EXPECT_NEAR(result.gt_length_m, result.rec_length_m, 1e-9) << name;
  }
  EXPECT_NEAR(accuracy.classes.at("lane_marking").gt_length_m, 100.0, 1e-9);
  EXPECT_NEAR(accuracy.all().gt_length_m, 100.0 + PolylineLengthM(gt[1]), 1e-9);
  EXPECT_EQ(accuracy.all().num_rec_matched, accuracy.all().num_rec_samples);
}

TEST(EdgeAccuracy, LateralOffsetOf15Centimetres) {
  const EdgeAccuracy accuracy = Evaluate({Line("lane_marking", {0, 0, 0}, {100, 0, 0})},
                                         {Line("lane_marking", {0, 0.15, 0}, {100, 0.15, 0})});
  const ClassAccuracy& all = accuracy.all();
  EXPECT_DOUBLE_EQ(all.precision[1], 0.0);
  EXPECT_DOUBLE_EQ(all.recall[1], 0.0);
  EXPECT_DOUBLE_EQ(all.f1[1], 0.0);
  EXPECT_DOUBLE_EQ(all.precision[2], 1.0);
  EXPECT_DOUBLE_EQ(all.recall[2], 1.0);
  EXPECT_NEAR(all.mean_m, 0.15, 1e-9);
  EXPECT_NEAR(all.median_m, 0.15, 1e-9);
  EXPECT_NEAR(all.p95_m, 0.15, 1e-9);
  EXPECT_NEAR(all.mean_vertical_m, 0.0, 1e-12);
}

TEST(EdgeAccuracy, HalfMissingReconstruction) {
  const EdgeAccuracy accuracy = Evaluate({Line("lane_marking", {0, 0, 0}, {100, 0, 0})},
                                         {Line("lane_marking", {0, 0, 0}, {50, 0, 0})});
  const ClassAccuracy& all = accuracy.all();
  for (size_t k = 0; k < accuracy.thresholds_m.size(); ++k) {
    EXPECT_DOUBLE_EQ(all.precision[k], 1.0);
    // Ground truth within t of the reconstruction's end also counts: 0.5 + t / 100.
    EXPECT_NEAR(all.recall[k], 0.5 + accuracy.thresholds_m[k] / 100.0, 0.0006);
  }
  EXPECT_NEAR(all.f1[0], 2.0 * 0.5005 / 1.5005, 1e-3);
  EXPECT_NEAR(all.gt_length_m, 100.0, 1e-9);
  EXPECT_NEAR(all.rec_length_m, 50.0, 1e-9);
  EXPECT_NEAR(all.mean_m, 0.0, 1e-9);
}

TEST(EdgeAccuracy, WrongClassNeverMatches) {
  const EdgeAccuracy accuracy = Evaluate({Line("lane_marking", {0, 0, 0}, {10, 0, 0})},
                                         {Line("curb", {0, 0, 0}, {10, 0, 0})});
  const ClassAccuracy& lane = accuracy.classes.at("lane_marking");
  const ClassAccuracy& curb = accuracy.classes.at("curb");
  for (size_t k = 0; k < accuracy.thresholds_m.size(); ++k) {
    EXPECT_DOUBLE_EQ(accuracy.all().precision[k], 0.0);
    EXPECT_DOUBLE_EQ(accuracy.all().recall[k], 0.0);
    EXPECT_DOUBLE_EQ(lane.recall[k], 0.0);
    EXPECT_TRUE(std::isnan(lane.precision[k]));  // nothing reconstructed of that class
    EXPECT_DOUBLE_EQ(curb.precision[k], 0.0);
    EXPECT_TRUE(std::isnan(curb.recall[k]));
    EXPECT_TRUE(std::isnan(curb.f1[k]));
  }
  EXPECT_EQ(accuracy.all().num_rec_matched, 0);
  EXPECT_TRUE(std::isnan(accuracy.all().mean_m));
}

TEST(EdgeAccuracy, CoverageExcludesOutsideSamples) {
  // Seen: x in [0, 50). The reconstruction misses x > 50 and has a spurious edge at y = 20,
  // both outside, so neither counts.
  const Coverage seen = *Coverage::FromPolygons({{{0, -5}, {50, -5}, {50, 5}, {0, 5}}});
  const EdgeAccuracy accuracy = Evaluate({Line("lane_marking", {0, 0, 0}, {100, 0, 0})},
                                         {Line("lane_marking", {0, 0, 0}, {50, 0, 0}),
                                          Line("lane_marking", {0, 20, 0}, {50, 20, 0})},
                                         seen);
  const ClassAccuracy& all = accuracy.all();
  EXPECT_NEAR(all.gt_length_m, 50.0, 1e-9);
  EXPECT_NEAR(all.rec_length_m, 50.0, 1e-9);
  EXPECT_EQ(all.num_gt_samples, 1000);
  for (size_t k = 0; k < accuracy.thresholds_m.size(); ++k) {
    EXPECT_DOUBLE_EQ(all.precision[k], 1.0);
    EXPECT_DOUBLE_EQ(all.recall[k], 1.0);
  }
  const EdgeAccuracy unmasked = Evaluate({Line("lane_marking", {0, 0, 0}, {100, 0, 0})},
                                         {Line("lane_marking", {0, 0, 0}, {50, 0, 0}),
                                          Line("lane_marking", {0, 20, 0}, {50, 20, 0})});
  EXPECT_NEAR(unmasked.all().precision[3], 0.5, 1e-9);
  EXPECT_NEAR(unmasked.all().recall[3], 0.505, 1e-9);
}

TEST(EdgeAccuracy, SpuriousEdgesBeyondMatchDistanceOnlyLowerPrecision) {
  const EdgeAccuracy accuracy = Evaluate({Line("lane_marking", {0, 0, 0}, {100, 0, 0})},
                                         {Line("lane_marking", {0, 0.1, 0}, {100, 0.1, 0}),
                                          Line("lane_marking", {0, 5, 0}, {100, 5, 0})});
  const ClassAccuracy& all = accuracy.all();
  EXPECT_NEAR(all.precision[3], 0.5, 1e-12);
  EXPECT_NEAR(all.recall[3], 1.0, 1e-12);
  EXPECT_EQ(all.num_rec_matched, all.num_rec_samples / 2);
  EXPECT_NEAR(all.mean_m, 0.1, 1e-9);  // the far edge is not averaged in
}

TEST(EdgeAccuracy, VerticalErrorAtTheNearestPoint) {
  // Ground truth rises 1 m over 10 m; the reconstruction is 0.3 m too high throughout.
  const EdgeAccuracy accuracy = Evaluate({Line("curb", {0, 0, 0}, {10, 0, 1})},
                                         {Line("curb", {0, 0, 0.3}, {10, 0, 1.3})});
  EXPECT_NEAR(accuracy.all().mean_vertical_m, 0.3, 1e-9);
  EXPECT_NEAR(accuracy.all().mean_m, 0.0, 1e-9);
}

TEST(EdgeAccuracy, PercentilesOfKnownErrors) {
  // Four 10 m pieces offset by 0.07, 0.15, 0.3 and 0.45 m: a quarter of the samples each.
  const double offsets_m[] = {0.07, 0.15, 0.3, 0.45};
  std::vector<Edge> gt;
  std::vector<Edge> rec;
  for (int i = 0; i < 4; ++i) {
    const double y = 10.0 * i;
    gt.push_back(Line("lane_marking", {0, y, 0}, {10, y, 0}));
    rec.push_back(Line("lane_marking", {0, y + offsets_m[i], 0}, {10, y + offsets_m[i], 0}));
  }
  const ClassAccuracy all = Evaluate(gt, rec).all();
  EXPECT_EQ(all.num_rec_samples, 800);
  EXPECT_NEAR(all.mean_m, (0.07 + 0.15 + 0.3 + 0.45) / 4.0, 1e-9);
  EXPECT_NEAR(all.median_m, (0.15 + 0.3) / 2.0, 1e-9);  // between the 2nd and 3rd quarter
  EXPECT_NEAR(all.p95_m, 0.45, 1e-9);
  EXPECT_DOUBLE_EQ(all.precision[0], 0.0);
  EXPECT_DOUBLE_EQ(all.precision[1], 0.25);
  EXPECT_DOUBLE_EQ(all.precision[2], 0.5);
  EXPECT_DOUBLE_EQ(all.precision[3], 1.0);
}

TEST(EdgeAccuracy, ExportsPerSampleErrors) {
  EdgeEvalOptions options;
  options.export_sample_errors = true;
  const EdgeAccuracy accuracy = Evaluate({Line("lane_marking", {0, 0, 0}, {10, 0, 0})},
                                         {Line("lane_marking", {0, 0.15, 0.2}, {10, 0.15, 0.2}),
                                          Line("lane_marking", {0, 9, 0}, {1, 9, 0})},
                                         Coverage::Everywhere(),
                                         options);
  ASSERT_EQ(accuracy.rec_errors.size(), 200u + 20u);
  ASSERT_EQ(accuracy.gt_errors.size(), 200u);
  EXPECT_NEAR(accuracy.rec_errors[0].horizontal_m, 0.15, 1e-9);
  EXPECT_NEAR(accuracy.rec_errors[0].vertical_m, 0.2, 1e-9);
  EXPECT_EQ(accuracy.class_names[static_cast<size_t>(accuracy.rec_errors[0].class_index)],
            "lane_marking");
  EXPECT_TRUE(std::isinf(accuracy.rec_errors.back().horizontal_m));
  EXPECT_NEAR(accuracy.gt_errors[7].horizontal_m, 0.15, 1e-9);
  EXPECT_NEAR(accuracy.gt_errors[7].vertical_m, -0.2, 1e-9);
  EXPECT_TRUE(Evaluate({}, {}).rec_errors.empty());
}

TEST(EdgeAccuracy, RejectsBadInput) {
  const std::vector<Edge> good = {Line("lane_marking", {0, 0, 0}, {1, 0, 0})};
  const absl::Status reserved =
      EvaluateEdges(good, {Line("all", {0, 0, 0}, {1, 0, 0})}, Coverage::Everywhere(), {})
          .status();
  EXPECT_EQ(reserved.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(reserved.message(), "reconstructed[0].edge_class: \"all\" is reserved");
  const absl::Status not_finite =
      EvaluateEdges({Line("curb", {0, 0, 0}, {std::nan(""), 0, 0})}, good,
                    Coverage::Everywhere(), {})
          .status();
  EXPECT_EQ(not_finite.message(), "ground_truth[0].points[1]: not finite");
  EdgeEvalOptions options;
  options.thresholds_m = {0.1, 0.05};
  EXPECT_FALSE(EvaluateEdges(good, good, Coverage::Everywhere(), options).ok());
  options = EdgeEvalOptions();
  options.max_match_distance_m = 0.2;
  EXPECT_FALSE(options.Validate().ok());
}

TEST(EdgeAccuracy, EmptySetsGiveUndefinedShares) {
  const EdgeAccuracy accuracy = Evaluate({}, {});
  ASSERT_EQ(accuracy.classes.size(), 1u);
  EXPECT_TRUE(std::isnan(accuracy.all().precision[0]));
  EXPECT_TRUE(std::isnan(accuracy.all().recall[0]));
  EXPECT_EQ(accuracy.all().gt_length_m, 0.0);
  EXPECT_FALSE(accuracy.BriefReport().empty());
}

// Five lines along x and five along y, 20 m apart, over origin + [10, 90]^2.
std::vector<Edge> Grid(const Eigen::Vector2d& origin_m) {
  std::vector<Edge> edges;
  for (int i = 0; i < 5; ++i) {
    const double c = 10.0 + 20.0 * i;
    const double x = origin_m.x();
    const double y = origin_m.y();
    edges.push_back(Line("lane_marking", {x + 10, y + c, 0}, {x + 90, y + c, 0}));
    edges.push_back(Line(i % 2 == 0 ? "curb" : "lane_marking",
                         {x + c, y + 10, 0.1 * i},
                         {x + c, y + 90, 0.1 * i}));
  }
  return edges;
}

// Rotation by yaw about `centre_m`, then a shift.
Rigid2d RotationAbout(double yaw_rad,
                      const Eigen::Vector2d& centre_m,
                      const Eigen::Vector2d& shift_m) {
  Rigid2d transform{yaw_rad, Eigen::Vector2d::Zero()};
  transform.translation_m = centre_m - transform.Rotation() * centre_m + shift_m;
  return transform;
}

std::vector<Edge> Transformed(std::vector<Edge> edges, const Rigid2d& transform) {
  for (Edge& edge : edges) {
    for (Eigen::Vector3d& point : edge.points) point = transform * point;
  }
  return edges;
}

TEST(EdgeAccuracyRelative, AlignmentRemovesAKnownRotationAndShift) {
  const std::vector<Edge> gt = Grid({0, 0});
  const Rigid2d rec_from_gt = RotationAbout(0.5 * kDegToRad, {50, 50}, {1.2, -0.7});
  const std::vector<Edge> rec = Transformed(gt, rec_from_gt);

  const EdgeAccuracy absolute = Evaluate(gt, rec);
  EXPECT_GT(absolute.all().mean_m, 0.5);
  EXPECT_LT(absolute.all().precision[3], 0.5);

  RelativeEvalOptions options;
  options.eval.export_sample_errors = true;
  const absl::StatusOr<RelativeAccuracy> relative =
      EvaluateEdgesRelative(gt, rec, Coverage::Everywhere(), options);
  ASSERT_TRUE(relative.ok()) << relative.status();
  ASSERT_EQ(relative->tiles.size(), 1u);
  EXPECT_EQ(relative->num_tiles_aligned, 1);
  const TileAlignmentReport& tile = relative->tiles[0];
  EXPECT_EQ(tile.tile, SquareTileId(0, 0));
  EXPECT_TRUE(tile.alignment.converged) << tile.alignment.message;
  const Rigid2d residual = tile.alignment.reference_from_input * rec_from_gt;
  EXPECT_NEAR(residual.yaw_rad, 0.0, 1e-9);
  EXPECT_LT(residual.translation_m.norm(), 1e-6);

  const ClassAccuracy& all = relative->accuracy.all();
  EXPECT_LT(all.mean_m, 1e-3);
  EXPECT_LT(all.p95_m, 1e-3);
  EXPECT_NEAR(all.mean_vertical_m, 0.0, 1e-9);
  for (size_t k = 0; k < all.precision.size(); ++k) {
    EXPECT_DOUBLE_EQ(all.precision[k], 1.0);
    EXPECT_DOUBLE_EQ(all.recall[k], 1.0);
  }
  ASSERT_EQ(relative->accuracy.rec_errors.size(), static_cast<size_t>(all.num_rec_samples));
  for (const SampleError& error : relative->accuracy.rec_errors) {
    ASSERT_LT(error.horizontal_m, 1e-3);
    ASSERT_EQ(error.tile, SquareTileId(0, 0));
  }
}

TEST(EdgeAccuracyRelative, EachTileGetsItsOwnAlignment) {
  std::vector<Edge> gt = Grid({0, 0});
  const std::vector<Edge> east = Grid({400, 0});
  gt.insert(gt.end(), east.begin(), east.end());
  std::vector<Edge> rec =
      Transformed(Grid({0, 0}), RotationAbout(0.3 * kDegToRad, {50, 50}, {0.8, 0.5}));
  const std::vector<Edge> rec_east =
      Transformed(east, RotationAbout(-0.4 * kDegToRad, {450, 50}, {-1.1, 0.6}));
  rec.insert(rec.end(), rec_east.begin(), rec_east.end());

  const absl::StatusOr<RelativeAccuracy> relative =
      EvaluateEdgesRelative(gt, rec, Coverage::Everywhere(), RelativeEvalOptions());
  ASSERT_TRUE(relative.ok()) << relative.status();
  ASSERT_EQ(relative->tiles.size(), 2u);
  EXPECT_EQ(relative->num_tiles_aligned, 2);
  EXPECT_LT(relative->accuracy.all().p95_m, 1e-3);
  EXPECT_DOUBLE_EQ(relative->accuracy.all().recall[0], 1.0);
  ASSERT_EQ(relative->gt_from_rec.size(), 2u);

  // Edges moved by their tile's alignment land on the truth, each whole.
  const std::vector<Edge> moved = MoveEdgesByTile(rec, *relative, RelativeEvalOptions());
  ASSERT_EQ(moved.size(), gt.size());
  double worst_m = 0.0;
  for (size_t e = 0; e < moved.size(); ++e) {
    ASSERT_EQ(moved[e].points.size(), gt[e].points.size());
    for (size_t i = 0; i < moved[e].points.size(); ++i) {
      worst_m = std::max(worst_m, (moved[e].points[i] - gt[e].points[i]).norm());
    }
  }
  EXPECT_LT(worst_m, 1e-6);
  // An edge across the border goes with the tile of its vertex mean (the west one here), all
  // of it; one in a tile without samples stays where it is.
  Edge across;
  across.edge_class = rec[0].edge_class;
  across.points = {{390, 10, 0}, {395, 10, 0}, {398, 10, 0}, {405, 10, 0}};
  Edge elsewhere = across;
  for (Eigen::Vector3d& p : elsewhere.points) p.x() += 2000;
  const std::vector<Edge> extra = MoveEdgesByTile({across, elsewhere}, *relative, RelativeEvalOptions());
  ASSERT_EQ(extra.size(), 2u);
  const Rigid2d& west = relative->gt_from_rec.at(SquareTileId(0, 0));
  for (size_t i = 0; i < across.points.size(); ++i) {
    EXPECT_LT((extra[0].points[i] - west * across.points[i]).norm(), 1e-12) << i;
    EXPECT_EQ(extra[1].points[i], elsewhere.points[i]) << i;
  }
  EXPECT_GT((extra[0].points[3] - across.points[3]).norm(), 0.1);

  // A caller's tiling: everything in one tile cannot fit both offsets.
  RelativeEvalOptions one_tile;
  one_tile.tile_of = [](const Eigen::Vector2d&) { return TileId{42}; };
  const absl::StatusOr<RelativeAccuracy> merged =
      EvaluateEdgesRelative(gt, rec, Coverage::Everywhere(), one_tile);
  ASSERT_TRUE(merged.ok());
  ASSERT_EQ(merged->tiles.size(), 1u);
  EXPECT_EQ(merged->tiles[0].tile, TileId{42});
  EXPECT_GT(merged->accuracy.all().mean_m, 0.05);
}

TEST(EdgeAccuracyRelative, ScoresEachTileOnItsOwn) {
  // The west tile comes back exactly; the east one, shifted (the alignment takes that out),
  // misses one of its ten 80 m lines and adds a spurious 80 m line over 100 m from any truth.
  std::vector<Edge> gt = Grid({0, 0});
  const std::vector<Edge> east = Grid({400, 0});
  gt.insert(gt.end(), east.begin(), east.end());
  std::vector<Edge> rec = Grid({0, 0});
  std::vector<Edge> rec_east(east.begin() + 1, east.end());
  rec_east.push_back(Line("lane_marking", {410, 200, 0}, {490, 200, 0}));
  rec_east = Transformed(rec_east, RotationAbout(0.0, {450, 50}, {0.7, -0.4}));
  rec.insert(rec.end(), rec_east.begin(), rec_east.end());

  const absl::StatusOr<RelativeAccuracy> relative =
      EvaluateEdgesRelative(gt, rec, Coverage::Everywhere(), RelativeEvalOptions());
  ASSERT_TRUE(relative.ok()) << relative.status();
  const std::map<TileId, ClassAccuracy>& tiles = relative->accuracy.tiles;
  ASSERT_EQ(tiles.size(), 2u);
  const ClassAccuracy& west_tile = tiles.at(SquareTileId(0, 0));
  const ClassAccuracy& east_tile = tiles.at(SquareTileId(1, 0));
  for (size_t k = 0; k < west_tile.f1.size(); ++k) {
    EXPECT_DOUBLE_EQ(west_tile.f1[k], 1.0) << k;
    EXPECT_NEAR(east_tile.recall[k], 0.9, 0.01) << k;
    EXPECT_NEAR(east_tile.precision[k], 0.9, 0.01) << k;
  }
  EXPECT_LT(east_tile.mean_m, 1e-3);
  EXPECT_NEAR(east_tile.gt_length_m, 800.0, 1.0);
  EXPECT_NEAR(east_tile.rec_length_m, 800.0, 1.0);
  // The tiles split the samples of the whole.
  const ClassAccuracy& all = relative->accuracy.all();
  EXPECT_EQ(west_tile.num_rec_samples + east_tile.num_rec_samples, all.num_rec_samples);
  EXPECT_EQ(west_tile.num_gt_samples + east_tile.num_gt_samples, all.num_gt_samples);
  EXPECT_NEAR(all.recall[1], 0.95, 0.01);
  for (size_t k = 0; k < all.f1.size(); ++k) {
    EXPECT_EQ(west_tile.num_gt_within[k], west_tile.num_gt_samples) << k;
    EXPECT_EQ(west_tile.num_rec_within[k] + east_tile.num_rec_within[k], all.num_rec_within[k]) << k;
    EXPECT_EQ(west_tile.num_gt_within[k] + east_tile.num_gt_within[k], all.num_gt_within[k]) << k;
    EXPECT_DOUBLE_EQ(static_cast<double>(all.num_gt_within[k]) / all.num_gt_samples, all.recall[k]) << k;
  }

  // Pooled again, the tiles give the whole.
  const ClassAccuracy pooled = PoolAccuracies({&west_tile, &east_tile}, all.f1.size());
  for (size_t k = 0; k < all.f1.size(); ++k) EXPECT_NEAR(pooled.f1[k], all.f1[k], 1e-12) << k;
  EXPECT_NEAR(pooled.mean_m, all.mean_m, 1e-12);
  EXPECT_NEAR(pooled.gt_length_m, all.gt_length_m, 1e-6);
  EXPECT_TRUE(std::isnan(pooled.median_m));
  EXPECT_TRUE(std::isnan(PoolAccuracies({}, all.f1.size()).f1[0]));

  // The absolute evaluation has no tiles.
  EXPECT_TRUE(Evaluate(gt, rec).tiles.empty());
}

TEST(EdgeAccuracyRelative, UnalignedTilesAreStillScored) {
  const std::vector<Edge> gt = {Line("lane_marking", {0, 0, 0}, {100, 0, 0})};
  const std::vector<Edge> rec = {Line("lane_marking", {0, 0, 0}, {100, 0, 0}),
                                 Line("lane_marking", {1000, 0, 0}, {1100, 0, 0})};
  const absl::StatusOr<RelativeAccuracy> relative =
      EvaluateEdgesRelative(gt, rec, Coverage::Everywhere(), RelativeEvalOptions());
  ASSERT_TRUE(relative.ok()) << relative.status();
  EXPECT_EQ(relative->num_tiles_aligned, 1);
  EXPECT_EQ(relative->num_tiles_unaligned, 1);
  EXPECT_NEAR(relative->accuracy.all().precision[0], 0.5, 1e-12);
}

// Sanity of speed: about 50 km of random polylines (100 m each), reconstructed with a 3 cm
// offset and a little noise. Prints the time (about 1 s absolute and 2 s relative on one
// core, optimized); asserts only the metrics. Unoptimized builds (Debug, sanitizers) run
// tens of times slower through Eigen, so they evaluate a tenth of it.
#ifdef NDEBUG
constexpr int kRandomEdges = 500;
#else
constexpr int kRandomEdges = 50;
#endif

TEST(EdgeAccuracy, FiftyKilometresOfRandomEdges) {
  std::mt19937 rng(42);
  std::uniform_real_distribution<double> position(0.0, 3000.0);
  std::uniform_real_distribution<double> heading(-M_PI, M_PI);
  std::normal_distribution<double> turn(0.0, 0.05);
  std::normal_distribution<double> noise(0.0, 0.005);
  const char* const kClasses[] = {"lane_marking", "curb", "drivable_area"};
  std::vector<Edge> gt;
  std::vector<Edge> rec;
  for (int i = 0; i < kRandomEdges; ++i) {
    Edge edge{kClasses[i % 3], false, {}, 1};
    Eigen::Vector3d point(position(rng), position(rng), 0.0);
    double yaw = heading(rng);
    for (int j = 0; j <= 50; ++j) {  // 50 segments of 2 m
      edge.points.push_back(point);
      yaw += turn(rng);
      point += Eigen::Vector3d(2.0 * std::cos(yaw), 2.0 * std::sin(yaw), 0.01);
    }
    Edge reconstructed = edge;
    for (Eigen::Vector3d& p : reconstructed.points) {
      p += Eigen::Vector3d(0.03 + noise(rng), noise(rng), noise(rng));
    }
    gt.push_back(std::move(edge));
    rec.push_back(std::move(reconstructed));
  }
  const auto start = std::chrono::steady_clock::now();
  const EdgeAccuracy accuracy = Evaluate(gt, rec);
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  std::printf("%d km absolute: %.2f s, %lld + %lld samples\n%s",
              kRandomEdges / 10,
              seconds,
              static_cast<long long>(accuracy.all().num_gt_samples),
              static_cast<long long>(accuracy.all().num_rec_samples),
              accuracy.BriefReport().c_str());
  EXPECT_NEAR(accuracy.all().gt_length_m, 100.0 * kRandomEdges, 1.0);
  EXPECT_GT(accuracy.all().precision[1], 0.98);
  EXPECT_GT(accuracy.all().recall[1], 0.98);
  EXPECT_LT(accuracy.all().mean_m, 0.05);

  const auto relative_start = std::chrono::steady_clock::now();
  const absl::StatusOr<RelativeAccuracy> relative =
      EvaluateEdgesRelative(gt, rec, Coverage::Everywhere(), RelativeEvalOptions());
  ASSERT_TRUE(relative.ok());
  int iterations = 0;
  for (const TileAlignmentReport& tile : relative->tiles) iterations += tile.alignment.iterations;
  std::printf("%d km relative: %.2f s, %zu tiles, %d ICP iterations\n",
              kRandomEdges / 10,
              std::chrono::duration<double>(std::chrono::steady_clock::now() - relative_start)
                  .count(),
              relative->tiles.size(),
              iterations);
  EXPECT_LT(relative->accuracy.all().mean_m, accuracy.all().mean_m);
}

}  // namespace
}  // namespace semedge::eval
