// A small scenario through the real services (throwaway PostGIS, semedge-ingest as a child
// process, vehicles over loopback gRPC) and in process: the reports have every key, the two
// modes see the same data, and the figures are what the simulation allows.

#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <string>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "tools/eval/metrics/dash_recall.h"
#include "tools/eval/scenario/report.h"
#include "tools/eval/scenario/scenario.h"
#include "tools/eval/scenario/sweep.h"

namespace semedge::eval {
namespace {

namespace fs = std::filesystem;

class EvalScenarioTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    absl::StatusOr<vehicle_sim::World> world = vehicle_sim::BuildWorld(Options("").world);
    ASSERT_TRUE(world.ok()) << world.status();
    world_ = new vehicle_sim::World(std::move(*world));
    root_ = new fs::path(fs::temp_directory_path() / absl::StrCat("semedge-eval-test-", getpid()));
  }
  static void TearDownTestSuite() {
    fs::remove_all(*root_);
    delete root_;
    delete world_;
  }

  static ScenarioOptions Options(const std::string& out) {
    ScenarioOptions options;
    options.world.seed = 2;
    options.record.sessions = 2;
    options.record.seed = 4;
    options.record.km_per_session = 0.4;
    options.record.threads = 2;
    options.bin_dir = SEMEDGE_BIN_DIR;
    options.vehicles = 2;
    options.out_dir = out;
    options.progress = false;
    return options;
  }

  static nlohmann::json Run(bool inproc) {
    ScenarioOptions options = Options((*root_ / (inproc ? "inproc" : "services")).string());
    options.inproc = inproc;
    return Run(options, nullptr);
  }

  // The report's JSON; `out` (may be null) takes the result.
  static nlohmann::json Run(const ScenarioOptions& options, ScenarioResult* out) {
    fs::create_directories(options.out_dir);
    absl::StatusOr<ScenarioResult> result = RunScenario(options, *world_);
    EXPECT_TRUE(result.ok()) << result.status();
    if (!result.ok()) return nullptr;
    if (out != nullptr) *out = *result;
    absl::StatusOr<Report> report = WriteReport(options, *result, *world_);
    EXPECT_TRUE(report.ok()) << report.status();
    if (!report.ok()) return nullptr;
    std::ifstream file(fs::path(options.out_dir) / "report.json");
    return nlohmann::json::parse(file);
  }

  static vehicle_sim::World* world_;
  static fs::path* root_;
};

vehicle_sim::World* EvalScenarioTest::world_ = nullptr;
fs::path* EvalScenarioTest::root_ = nullptr;

TEST_F(EvalScenarioTest, ServicesAndInprocReportTheSameData) {
  const nlohmann::json services = Run(false);
  const nlohmann::json inproc = Run(true);
  ASSERT_TRUE(services.is_object());
  ASSERT_TRUE(inproc.is_object());
  for (const char* key : {"mode", "scenario", "accuracy", "gps_bound_m", "trajectory", "bandwidth", "runtime_s",
                          "peak_rss_mib"}) {
    EXPECT_TRUE(services.contains(key)) << key;
    EXPECT_TRUE(inproc.contains(key)) << key;
  }
  EXPECT_EQ(services["mode"], "services");
  EXPECT_EQ(inproc["mode"], "inproc");
  for (const char* key : {"world", "bbox", "sessions", "seed", "gps_sigma_m", "km_driven", "keyframes"}) {
    EXPECT_TRUE(services["scenario"].contains(key)) << key;
  }
  EXPECT_NEAR(services["scenario"]["km_driven"].get<double>(), 0.8, 0.1);
  EXPECT_EQ(services["scenario"]["keyframes"], inproc["scenario"]["keyframes"]);
  EXPECT_GT(services["scenario"]["keyframes"].get<int>(), 0.8 * 1000 / 6.0);  // a keyframe every 6 m or so

  // What the database holds is what was recorded: the same trajectory error to the bit.
  EXPECT_EQ(services["trajectory"]["ate_frontend_m"], inproc["trajectory"]["ate_frontend_m"]);
  EXPECT_EQ(services["bandwidth"]["bytes_per_km"], inproc["bandwidth"]["bytes_per_km"]);
  // Before merge the keyframes are where GPS put them: metres off, not tens.
  const double ate = services["trajectory"]["ate_frontend_m"].get<double>();
  EXPECT_GT(ate, 0.1);
  EXPECT_LT(ate, 8.0);
  // Two sessions: the bound lies between sqrt(2/pi) * 1.5 / sqrt(2) and the one-session value.
  const double bound = services["gps_bound_m"].get<double>();
  EXPECT_GE(bound, std::sqrt(2 / M_PI) * 1.5 / std::sqrt(2.0) - 1e-9);
  EXPECT_LE(bound, std::sqrt(2 / M_PI) * 1.5 + 1e-9);

  EXPECT_GT(services["peak_rss_mib"]["ingest"].get<double>(), 1.0);
  EXPECT_FALSE(inproc["peak_rss_mib"].contains("ingest"));
  EXPECT_TRUE(services["runtime_s"].contains("total"));
  EXPECT_TRUE(services["runtime_s"].contains("ingest"));
  // The merge ran in both modes, on the same inputs, to the same poses.
  EXPECT_FALSE(services["stages"]["missing"].contains("merge"));
  const nlohmann::json& merged = services["trajectory"];
  EXPECT_EQ(merged["ate_merged_m"], inproc["trajectory"]["ate_merged_m"]);
  EXPECT_EQ(merged["registration_success"], inproc["trajectory"]["registration_success"]);
  EXPECT_EQ(merged["tiles_merged"], inproc["trajectory"]["tiles_merged"]);
  EXPECT_GE(merged["tiles_merged"].get<int>(), 1);
  EXPECT_LT(merged["ate_merged_m"].get<double>(), ate);
  EXPECT_GT(merged["inter_session_pairs_tried"].get<int>(), 0);
  EXPECT_GT(merged["registration_success"].get<double>(), 0.0);
  EXPECT_LE(merged["registration_success"].get<double>(), 1.0);
  // Where the two sessions share the road, the merge places them against each other far better
  // than their GPS does.
  EXPECT_GT(merged["inter_session_merged"]["pairs"].get<int64_t>(), 0);
  EXPECT_EQ(merged["inter_session_merged"], inproc["trajectory"]["inter_session_merged"]);
  EXPECT_EQ(merged["inter_session_frontend"], inproc["trajectory"]["inter_session_frontend"]);
  EXPECT_LT(merged["inter_session_merged"]["mean_m"].get<double>(),
            0.5 * merged["inter_session_frontend"]["mean_m"].get<double>());
  // Orientations against the truth, every keyframe: off by a degree or so on these two short
  // drives over hills (about 20 mrad rms before and after the merge), not by the tens of degrees
  // that a frame mixed up would give.
  EXPECT_EQ(merged["rotation_merged"], inproc["trajectory"]["rotation_merged"]);
  for (const char* poses : {"rotation_frontend", "rotation_merged"}) {
    EXPECT_EQ(merged[poses]["keyframes"], services["scenario"]["keyframes"]) << poses;
    EXPECT_GT(merged[poses]["rms_angle_mrad"].get<double>(), 0.0) << poses;
    EXPECT_LT(merged[poses]["rms_angle_mrad"].get<double>(), 60.0) << poses;
  }
  EXPECT_GT(services["peak_rss_mib"]["merge-0"].get<double>(), 1.0);
  EXPECT_GT(services["peak_rss_mib"]["reconstruct-0"].get<double>(), 1.0);
  EXPECT_GT(services["peak_rss_mib"]["tiles"].get<double>(), 1.0);
  EXPECT_TRUE(services["stages"]["missing"].empty());

  // The map read back through the tile server is the one reconstructed in process (to the
  // WKT precision of the store: 1e-10 degrees, 0.1 mm in height).
  EXPECT_EQ(services["map"]["edges"], inproc["map"]["edges"]);
  EXPECT_GT(services["map"]["edges"].get<int>(), 10);
  for (const char* kind : {"absolute", "relative"}) {
    const nlohmann::json& a = services["accuracy"][kind]["all"];
    const nlohmann::json& b = inproc["accuracy"][kind]["all"];
    ASSERT_TRUE(a.is_object()) << kind;
    for (const char* key : {"mean_m", "median_m"}) {
      EXPECT_NEAR(a[key].get<double>(), b[key].get<double>(), 1e-3) << kind << " " << key;
    }
    EXPECT_NEAR(a["rec_length_m"].get<double>(), b["rec_length_m"].get<double>(), 0.02) << kind;
    for (const char* t : {"0.05", "0.1", "0.2", "0.5"}) EXPECT_NEAR(a["f1"][t].get<double>(), b["f1"][t].get<double>(), 2e-3);
  }
  // Dashes of dashed lines: the same in both modes; after each tile's alignment a good share
  // is found apart (0.49 with these two short drives; the standard scenario's figure comes
  // from scripts/bench.sh eval, in build/bench/eval.json).
  ASSERT_TRUE(services["accuracy"]["dashes"].is_object());
  EXPECT_EQ(services["accuracy"]["dashes"]["tolerance_m"].get<double>(), DashRecallOptions().tolerance_m);
  for (const char* kind : {"absolute", "relative"}) {
    const nlohmann::json& a = services["accuracy"]["dashes"][kind];
    ASSERT_TRUE(a.is_object()) << kind;
    ASSERT_GT(a["seen"].get<int>(), 10) << kind;
    EXPECT_EQ(a["seen"], inproc["accuracy"]["dashes"][kind]["seen"]) << kind;
    EXPECT_NEAR(a["separate"].get<int>(), inproc["accuracy"]["dashes"][kind]["separate"].get<int>(), 1) << kind;
  }
  EXPECT_GT(services["accuracy"]["dashes"]["relative"]["recall"].get<double>(), 0.3)
      << services["accuracy"]["dashes"].dump();
  // The relative accuracy per processing tile, the worst F1@0.1 first: the tiles split the
  // ground truth and the map between them, and the same tiles come out of both modes.
  {
    const nlohmann::json& tiles = services["accuracy"]["relative_per_tile"];
    ASSERT_TRUE(tiles.is_array());
    ASSERT_GE(tiles.size(), 1u);
    EXPECT_EQ(tiles.size(), inproc["accuracy"]["relative_per_tile"].size());
    double gt_length_m = 0.0, rec_length_m = 0.0, previous_f1 = -1.0;
    for (const nlohmann::json& tile : tiles) {
      gt_length_m += tile["gt_length_m"].get<double>();
      rec_length_m += tile["rec_length_m"].get<double>();
      if (tile["f1"]["0.1"].is_null()) continue;
      EXPECT_GE(tile["f1"]["0.1"].get<double>(), previous_f1) << tile.dump();
      previous_f1 = tile["f1"]["0.1"].get<double>();
    }
    const nlohmann::json& all = services["accuracy"]["relative"]["all"];
    EXPECT_NEAR(gt_length_m, all["gt_length_m"].get<double>(), 1e-6 * gt_length_m);
    EXPECT_NEAR(rec_length_m, all["rec_length_m"].get<double>(), 1e-6 * rec_length_m);
    const nlohmann::json& groups = services["accuracy"]["relative_by_groups"];
    EXPECT_EQ(groups["one_group"]["tiles"].get<size_t>() + groups["several_groups"]["tiles"].get<size_t>(),
              tiles.size());
  }
  {
    std::ifstream md(*root_ / "services" / "report.md");
    const std::string text((std::istreambuf_iterator<char>(md)), std::istreambuf_iterator<char>());
    EXPECT_NE(text.find("dashes apart, absolute"), std::string::npos);
    EXPECT_NE(text.find("dashes apart, relative"), std::string::npos);
    EXPECT_NE(text.find("worst tiles, F1@0.1"), std::string::npos);
    EXPECT_NE(text.find("tiles merged as one group"), std::string::npos);
  }
  // Two sessions: the map lies within decimetres of the truth, its shape closer still.
  EXPECT_GT(services["accuracy"]["absolute"]["all"]["f1"]["0.5"].get<double>(), 0.4);
  EXPECT_GT(services["accuracy"]["relative"]["all"]["f1"]["0.2"].get<double>(),
            services["accuracy"]["absolute"]["all"]["f1"]["0.2"].get<double>());

  for (const char* file : {"report.md", "map.png", "keyframe_error_histogram.png", "merged_keyframe_error_histogram.png",
                           "trajectories/truth.tum", "trajectories/frontend.tum", "trajectories/merged.tum", "map_edges.png",
                           "edge_error_histogram.png", "f1_threshold.png", "rotation_error.png"}) {
    EXPECT_TRUE(fs::exists(*root_ / "services" / file)) << file;
    EXPECT_GT(fs::file_size(*root_ / "services" / file), 100u) << file;
  }
}

// Attached mode measures a stack that runs already (here one kept up by an earlier run, its
// database holding that run's drive too): nothing is started or stopped, the stack's own
// workers merge and reconstruct as the submaps arrive, and only this run's drives are measured.
TEST_F(EvalScenarioTest, AttachedModeMeasuresARunningStack) {
  ScenarioOptions first = Options((*root_ / "stack").string());
  first.record.sessions = 1;
  first.record.seed = 6;
  first.record.km_per_session = 0.3;
  first.merge_workers = 1;
  first.reconstruct_workers = 1;
  first.keep_serving = true;
  ScenarioResult kept;
  ASSERT_TRUE(Run(first, &kept).is_object());
  const std::shared_ptr<ServiceStack> stack = kept.stack;
  ASSERT_NE(stack, nullptr);

  ScenarioOptions options = Options((*root_ / "attached").string());
  options.db_url = stack->db_url;
  options.ingest_target = stack->ingest_target;
  options.tiles_target = stack->tiles_grpc_target;
  options.token_secret_file = stack->token_secret_file;
  options.jobs_timeout_s = 300;
  ScenarioResult result;
  const nlohmann::json attached = Run(options, &result);
  ASSERT_TRUE(attached.is_object());
  EXPECT_EQ(attached["mode"], "attached");
  // This run's drives only, though the database holds the first run's too.
  EXPECT_EQ(attached["scenario"]["keyframes"], result.record.keyframes);
  EXPECT_EQ(result.submaps_stored, result.record.submaps);
  EXPECT_EQ(result.bytes_stored, result.record.bytes);
  EXPECT_EQ(result.keyframes_by_session.size(), 2u);
  // The stack's workers merged (the tiles now hold three sessions) and reconstructed.
  EXPECT_TRUE(attached["stages"]["missing"].empty());
  EXPECT_LT(attached["trajectory"]["ate_merged_m"].get<double>(), attached["trajectory"]["ate_frontend_m"].get<double>());
  EXPECT_GT(attached["trajectory"]["registration_success"].get<double>(), 0.0);
  EXPECT_GT(attached["map"]["edges"].get<int>(), 10);
  EXPECT_GT(attached["accuracy"]["absolute"]["all"]["f1"]["0.5"].get<double>(), 0.4);
  // Nothing of the stack is this run's to measure or to stop.
  EXPECT_FALSE(attached["peak_rss_mib"].contains("ingest"));
  EXPECT_FALSE(attached["peak_rss_mib"].contains("merge-0"));
  EXPECT_TRUE(stack->ingest->Running());
  EXPECT_TRUE(stack->tiles->Running());
  EXPECT_TRUE(stack->merge.at(0)->Running());

  // Bad use names what is missing.
  ScenarioOptions missing = options;
  missing.token_secret_file.clear();
  absl::StatusOr<ScenarioResult> refused = RunScenario(missing, *world_);
  ASSERT_FALSE(refused.ok());
  EXPECT_EQ(refused.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_TRUE(absl::StartsWith(refused.status().message(), "token_secret_file:")) << refused.status();
}

// The diagnostic that reconstructs from the true poses (or their positions or rotations): the
// map then lies nearer the world's markings, while the pose figures still measure the merge.
TEST_F(EvalScenarioTest, ReconstructsFromTheTruePosesWhenAsked) {
  std::map<TruthForMap, nlohmann::json> runs;
  for (TruthForMap which : {TruthForMap::kNone, TruthForMap::kPose, TruthForMap::kPosition}) {
    ScenarioOptions options = Options((*root_ / ("truth-" + std::to_string(static_cast<int>(which)))).string());
    options.inproc = true;
    options.reconstruct_from_truth = which;
    runs[which] = Run(options, nullptr);
    ASSERT_TRUE(runs[which].is_object());
    EXPECT_EQ(runs[which]["map_from"], MapPosesName(which));
    EXPECT_GT(runs[which]["map"]["edges"].get<int>(), 10);
  }
  const nlohmann::json& merged = runs[TruthForMap::kNone];
  EXPECT_EQ(merged["map_from"], "merged poses");
  EXPECT_GT(merged["trajectory"]["ate_merged_m"].get<double>(), 0.1);  // two sessions, GPS sigma 1.5 m
  EXPECT_EQ(merged["trajectory"]["ate_merged_m"], runs[TruthForMap::kPose]["trajectory"]["ate_merged_m"]);
  // The true poses take the merge's error out of the map (here 0.11 m against 0.28 mean error;
  // F1 at 0.1 m 0.52 against 0.26), the true positions beside merged rotations a part of it
  // (0.24 m, F1 0.32).
  const nlohmann::json& from_truth = runs[TruthForMap::kPose]["accuracy"]["absolute"]["all"];
  const nlohmann::json& from_positions = runs[TruthForMap::kPosition]["accuracy"]["absolute"]["all"];
  const nlohmann::json& from_merge = merged["accuracy"]["absolute"]["all"];
  EXPECT_LT(from_truth["mean_m"].get<double>(), 0.6 * from_merge["mean_m"].get<double>());
  EXPECT_GT(from_truth["f1"]["0.1"].get<double>(), from_merge["f1"]["0.1"].get<double>() + 0.15);
  EXPECT_LT(from_positions["mean_m"].get<double>(), 0.95 * from_merge["mean_m"].get<double>());
  EXPECT_GT(from_positions["f1"]["0.1"].get<double>(), from_merge["f1"]["0.1"].get<double>() + 0.03);

  // Only in process: the services reconstruct from what the merge stored. Unknown names are
  // refused by the flag's name.
  ScenarioOptions services = Options((*root_ / "truth-services").string());
  services.reconstruct_from_truth = TruthForMap::kPose;
  absl::StatusOr<ScenarioResult> refused = RunScenario(services, *world_);
  ASSERT_FALSE(refused.ok());
  EXPECT_EQ(refused.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_TRUE(absl::StartsWith(refused.status().message(), "reconstruct_from_truth:")) << refused.status();
  EXPECT_EQ(*ParseTruthForMap("rotation"), TruthForMap::kRotation);
  EXPECT_EQ(*ParseTruthForMap(""), TruthForMap::kNone);
  const absl::Status unknown = ParseTruthForMap("poses").status();
  EXPECT_EQ(unknown.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_TRUE(absl::StartsWith(unknown.message(), "reconstruct_from_truth:")) << unknown;
}

// The sweep over session counts: one run per count, the GPS bound falling with more
// sessions, the figures and the picture written.
TEST_F(EvalScenarioTest, SweepsTheNumberOfSessions) {
  ScenarioOptions options = Options((*root_ / "sweep").string());
  options.inproc = true;
  options.record.km_per_session = 0.3;
  fs::create_directories(options.out_dir);
  absl::StatusOr<nlohmann::json> sweep = RunSessionSweep(options, *world_, {1, 3});
  ASSERT_TRUE(sweep.ok()) << sweep.status();
  ASSERT_EQ(sweep->size(), 2u);
  EXPECT_EQ((*sweep)[0]["sessions"], 1);
  EXPECT_EQ((*sweep)[1]["sessions"], 3);
  EXPECT_GT((*sweep)[1]["keyframes"].get<int>(), (*sweep)[0]["keyframes"].get<int>());
  EXPECT_LT((*sweep)[1]["gps_bound_m"].get<double>(), (*sweep)[0]["gps_bound_m"].get<double>());
  EXPECT_TRUE((*sweep)[1]["absolute_mean_m"].is_number());
  for (const char* file : {"sweep.json", "sweep.png", "sweep/1/report.json", "sweep/3/report.json"}) {
    EXPECT_TRUE(fs::exists(*root_ / "sweep" / file)) << file;
  }
}

}  // namespace
}  // namespace semedge::eval
