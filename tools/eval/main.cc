// semedge-eval: runs a scenario through the system and measures the map against the
// simulated world's ground truth.
//
//   semedge-eval --world builtin --sessions 4 --seed 1 --out /tmp/eval
//   semedge-eval --osm FILE.osm.pbf --bbox 9.51,47.13,9.53,47.15 --sessions 20 --inproc --out DIR

#include <pthread.h>
#include <signal.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "common/util/env.h"
#include "absl/flags/usage.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_split.h"
#include "tools/eval/scenario/report.h"
#include "tools/eval/scenario/scenario.h"
#include "tools/eval/scenario/sweep.h"

ABSL_FLAG(std::string, world, "builtin", "'builtin' (a generated town) or 'osm' (with --osm)");
ABSL_FLAG(std::string, osm, "", "an OpenStreetMap .osm.pbf file to drive in");
ABSL_FLAG(std::string, bbox, "", "lon0,lat0,lon1,lat1 of the OSM area");
ABSL_FLAG(int, sessions, 4, "number of drives");
ABSL_FLAG(uint64_t, seed, 1, "seed of the world and the drives");
ABSL_FLAG(double, km_per_session, 2.0, "route length per drive, km");
ABSL_FLAG(double, gps_sigma, 1.5, "per-axis sigma of the simulated GPS bias, m");
ABSL_FLAG(bool, inproc, false, "run the core libraries in this process, without network and database");
ABSL_FLAG(std::string, reconstruct_from_truth, "",
          "with --inproc, a diagnostic: reconstruct the map from the true keyframe poses ('pose'), or from their true "
          "positions ('position') or rotations ('rotation') beside the merged rest, to tell the merge's share of the "
          "map's error from the reconstruction's");
ABSL_FLAG(std::string, db_url, "", "use this database instead of a throwaway PostGIS (attached mode: the stack's)");
ABSL_FLAG(std::string, ingest_target, "",
          "HOST:PORT of a running semedge-ingest: attached mode, measuring a stack that runs already (with "
          "--tiles_target, --token_secret_file and --db_url); its own workers merge and reconstruct");
ABSL_FLAG(std::string, tiles_target, "", "HOST:PORT of the running stack's semedge-tiles gRPC (attached mode)");
ABSL_FLAG(std::string, token_secret_file, "", "the running stack's vehicle token secret (attached mode)");
ABSL_FLAG(double, jobs_timeout_s, 3600, "attached mode: give up when the stack's jobs are not done by then, s");
ABSL_FLAG(std::string, bin_dir, "", "where the service programs are (default: beside this program)");
ABSL_FLAG(int, vehicles, 4, "vehicles uploading at once");
ABSL_FLAG(int, threads, 2, "drives recorded in parallel");
ABSL_FLAG(int, descriptor_bits, 256, "bits of each landmark descriptor the vehicles upload (64, 128, 192 or 256)");
ABSL_FLAG(double, contour_range_m, -1,
          "contours the vehicles upload, of ground up to this far ahead, m (0: all; default: the recorder's)");
ABSL_FLAG(bool, ground_scale, true,
          "the vehicles take the odometer's scale from the markings' ground motion (else from GPS alone)");
ABSL_FLAG(bool, estimate_body_pitch, true,
          "estimate each drive's body pitch against the road before the ground scale and the submaps (else level)");
ABSL_FLAG(double, body_pitch_sigma_mrad, 0.0,
          "sigma of each drive's static body pitch against the road (load), mrad (0: none)");
ABSL_FLAG(int, merge_workers, 2, "semedge-merge processes (services mode; attached mode starts none)");
ABSL_FLAG(int, reconstruct_workers, 2, "semedge-reconstruct processes (services mode; attached mode starts none)");
ABSL_FLAG(double, merge_margin_m, 40.0,
          "submaps and keyframes this close to a tile join its merge, metres (the merge workers' --margin_m; "
          "attached mode: the stack's own setting applies)");
ABSL_FLAG(bool, serve, false, "keep the services up after the report until interrupted (services mode)");
ABSL_FLAG(std::string, out, "", "output directory (report.json, report.md, pictures)");
ABSL_FLAG(std::string, sweep_sessions, "",
          "e.g. 1,2,5,10,20: also run the scenario with each number of sessions and report accuracy "
          "against it beside the GPS-averaging bound (DIR/sweep.json, DIR/sweep.png)");

namespace semedge::eval {
namespace {

int Main(const char* argv0) {
  ScenarioOptions options;
  options.world.seed = absl::GetFlag(FLAGS_seed);
  if (!absl::GetFlag(FLAGS_osm).empty() || absl::GetFlag(FLAGS_world) == "osm") {
    options.world.kind = "osm";
    options.world.osm_path = absl::GetFlag(FLAGS_osm);
    if (options.world.osm_path.empty()) {
      std::cerr << "semedge-eval: --world osm needs --osm FILE\n";
      return 2;
    }
  } else if (absl::GetFlag(FLAGS_world) != "builtin") {
    std::cerr << "semedge-eval: --world must be builtin or osm\n";
    return 2;
  }
  if (!absl::GetFlag(FLAGS_bbox).empty()) {
    if (absl::Status parsed = options.world.ParseBbox(absl::GetFlag(FLAGS_bbox)); !parsed.ok()) {
      std::cerr << "semedge-eval: --bbox: " << parsed.message() << "\n";
      return 2;
    }
  }
  options.out_dir = absl::GetFlag(FLAGS_out);
  if (options.out_dir.empty()) {
    std::cerr << "semedge-eval: --out DIR is required\n";
    return 2;
  }
  options.record.sessions = absl::GetFlag(FLAGS_sessions);
  options.record.seed = absl::GetFlag(FLAGS_seed);
  options.record.km_per_session = absl::GetFlag(FLAGS_km_per_session);
  options.record.gps.sigma_bias_m = absl::GetFlag(FLAGS_gps_sigma);
  options.record.threads = absl::GetFlag(FLAGS_threads);
  options.record.descriptor_bits = absl::GetFlag(FLAGS_descriptor_bits);
  if (absl::GetFlag(FLAGS_contour_range_m) >= 0) options.record.contour_range_m = absl::GetFlag(FLAGS_contour_range_m);
  options.record.ground_scale = absl::GetFlag(FLAGS_ground_scale);
  options.record.estimate_body_pitch = absl::GetFlag(FLAGS_estimate_body_pitch);
  options.record.drive.body_pitch_sigma_rad = 1e-3 * absl::GetFlag(FLAGS_body_pitch_sigma_mrad);
  options.inproc = absl::GetFlag(FLAGS_inproc);
  absl::StatusOr<TruthForMap> truth_for_map =
      ParseTruthForMap(absl::GetFlag(FLAGS_reconstruct_from_truth));
  if (!truth_for_map.ok()) {
    std::cerr << "semedge-eval: " << truth_for_map.status().message() << "\n";
    return 2;
  }
  options.reconstruct_from_truth = *truth_for_map;
  if (options.reconstruct_from_truth != TruthForMap::kNone && !options.inproc) {
    std::cerr << "semedge-eval: --reconstruct_from_truth goes with --inproc\n";
    return 2;
  }
  options.db_url = absl::GetFlag(FLAGS_db_url);
  options.ingest_target = absl::GetFlag(FLAGS_ingest_target);
  options.tiles_target = absl::GetFlag(FLAGS_tiles_target);
  options.token_secret_file = absl::GetFlag(FLAGS_token_secret_file);
  options.jobs_timeout_s = absl::GetFlag(FLAGS_jobs_timeout_s);
  if (options.attached() || !options.tiles_target.empty() || !options.token_secret_file.empty()) {
    for (const auto& [flag, value] : {std::pair<const char*, std::string>{"--ingest_target", options.ingest_target},
                                      {"--tiles_target", options.tiles_target},
                                      {"--token_secret_file", options.token_secret_file},
                                      {"--db_url", options.db_url}}) {
      if (value.empty()) {
        std::cerr << "semedge-eval: attached mode needs " << flag
                  << " (with --ingest_target, --tiles_target, --token_secret_file and --db_url)\n";
        return 2;
      }
    }
    if (options.inproc || absl::GetFlag(FLAGS_serve) || !absl::GetFlag(FLAGS_sweep_sessions).empty()) {
      std::cerr << "semedge-eval: attached mode (--ingest_target) goes with none of --inproc, --serve, --sweep_sessions\n";
      return 2;
    }
  }
  options.vehicles = absl::GetFlag(FLAGS_vehicles);
  options.merge_workers = absl::GetFlag(FLAGS_merge_workers);
  options.reconstruct_workers = absl::GetFlag(FLAGS_reconstruct_workers);
  options.merge_margin_m = absl::GetFlag(FLAGS_merge_margin_m);
  options.bin_dir = absl::GetFlag(FLAGS_bin_dir);
  options.keep_serving = absl::GetFlag(FLAGS_serve) && !options.inproc;
  if (options.bin_dir.empty()) {
    options.bin_dir = std::filesystem::absolute(std::filesystem::path(argv0)).parent_path().string();
  }
  if (absl::Status valid = options.record.Validate(); !valid.ok()) {
    std::cerr << "semedge-eval: " << valid.message() << "\n";
    return 2;
  }

  std::vector<int> sweep_counts;
  for (absl::string_view part : absl::StrSplit(absl::GetFlag(FLAGS_sweep_sessions), ',', absl::SkipEmpty())) {
    int count = 0;
    if (!absl::SimpleAtoi(part, &count) || count < 1) {
      std::cerr << "semedge-eval: --sweep_sessions: '" << part << "' is not a positive number\n";
      return 2;
    }
    sweep_counts.push_back(count);
  }

  std::fprintf(stderr, "eval: building the %s world\n", options.world.kind.c_str());
  absl::StatusOr<vehicle_sim::World> world = vehicle_sim::BuildWorld(options.world);
  if (!world.ok()) {
    std::cerr << "semedge-eval: " << world.status().message() << "\n";
    return 1;
  }
  std::filesystem::create_directories(options.out_dir);
  absl::StatusOr<ScenarioResult> result = RunScenario(options, *world);
  if (!result.ok()) {
    std::cerr << "semedge-eval: " << result.status() << "\n";
    return 1;
  }
  absl::StatusOr<Report> report = WriteReport(options, *result, *world);
  if (!report.ok()) {
    std::cerr << "semedge-eval: report: " << report.status() << "\n";
    return 1;
  }
  std::cout << report->summary_table << "\nreport: " << options.out_dir << "/report.json, " << options.out_dir
            << "/report.md\n";
  for (const std::string& picture : report->pictures) std::cout << "picture: " << picture << "\n";
  if (!sweep_counts.empty()) {
    ScenarioOptions sweep_options = options;
    sweep_options.keep_serving = false;
    absl::StatusOr<nlohmann::json> sweep = RunSessionSweep(sweep_options, *world, sweep_counts);
    if (!sweep.ok()) {
      std::cerr << "semedge-eval: sweep: " << sweep.status() << "\n";
      return 1;
    }
    nlohmann::json with_sweep = report->json;
    with_sweep["sweep"] = *sweep;
    std::ofstream(std::filesystem::path(options.out_dir) / "report.json") << with_sweep.dump(2) << "\n";
    std::ofstream(std::filesystem::path(options.out_dir) / "report.md", std::ios::app)
        << "\n## Accuracy against the number of sessions\n\n![sweep](sweep.png)\n\nFigures: `sweep.json`.\n";
    std::cout << "\nsessions  gps bound  absolute mean  relative mean  F1@0.2 abs  F1@0.2 rel\n";
    for (const nlohmann::json& row : *sweep) {
      auto number = [](const nlohmann::json& v) { return v.is_number() ? v.get<double>() : NAN; };
      std::printf("%8d  %9.3f  %13.3f  %13.3f  %10.3f  %10.3f\n", row["sessions"].get<int>(),
                  number(row["gps_bound_m"]), number(row["absolute_mean_m"]), number(row["relative_mean_m"]),
                  number(row["absolute_f1_0.2"]), number(row["relative_f1_0.2"]));
    }
    std::cout << "picture: " << options.out_dir << "/sweep.png\n";
  }
  if (result->stack) {
    std::cout << "\nserving until interrupted (Ctrl-C):\n"
              << "  map viewer:     " << result->stack->tiles_http_url << "\n"
              << "  tiles (HTTP):   " << result->stack->tiles_http_url << "tiles/{z}/{x}/{y}.mvt, "
              << result->stack->tiles_http_url << "tiles.json, " << result->stack->tiles_http_url
              << "edges.geojson?bbox=lon0,lat0,lon1,lat1\n"
              << "  map (gRPC):     " << result->stack->tiles_grpc_target << " (semedge.v1.MapService)\n"
              << "  ingest (gRPC):  " << result->stack->ingest_target << "\n"
              << "  database:       " << result->stack->db_url << "\n"
              << "  vehicle tokens: signed with " << result->stack->token_secret_file << "\n"
              << std::flush;
    sigset_t signals;
    sigemptyset(&signals);
    sigaddset(&signals, SIGINT);
    sigaddset(&signals, SIGTERM);
    pthread_sigmask(SIG_BLOCK, &signals, nullptr);
    int received = 0;
    while (result->stack->ingest->Running()) {
      timespec wait{1, 0};
      received = sigtimedwait(&signals, nullptr, &wait);
      if (received > 0) break;
    }
    std::cout << "stopping\n";
    result->stack.reset();
  }
  return 0;
}

}  // namespace
}  // namespace semedge::eval

int main(int argc, char** argv) {
  absl::SetProgramUsageMessage("semedge-eval: runs a scenario through semedge and measures it against ground truth");
  semedge::util::AcceptDashedFlags(argc, argv);
  absl::ParseCommandLine(argc, argv);
  return semedge::eval::Main(argv[0]);
}
