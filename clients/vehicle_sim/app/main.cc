// semedge-vehicle-sim: a simulated fleet. Records deterministic drives (submaps plus ground
// truth) and replays them into an ingest service as concurrent vehicles.
//
//   semedge-vehicle-sim record --world builtin --sessions 4 --seed 1 --out DIR
//   semedge-vehicle-sim record --osm FILE.osm.pbf --bbox 9.51,47.13,9.53,47.15 --sessions 4 --out DIR
//   semedge-vehicle-sim replay DIR --target 127.0.0.1:50051 --vehicles 4 --token_secret_file F [--rate R]
//                                  [--tls_ca_file ca.crt] [--shard I/N]

#include <cstdio>
#include <iostream>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/flags/usage.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_split.h"
#include "clients/vehicle_sim/app/recorder.h"
#include "clients/vehicle_sim/app/replay.h"
#include "clients/vehicle_sim/app/world_spec.h"
#include "common/auth/tls.h"
#include "common/auth/token.h"
#include "common/util/env.h"

ABSL_FLAG(std::string, world, "builtin", "record: 'builtin' (a generated town) or 'osm' (with --osm)");
ABSL_FLAG(std::string, osm, "", "record: an OpenStreetMap .osm.pbf file to drive in");
ABSL_FLAG(std::string, bbox, "", "record: lon0,lat0,lon1,lat1 of the OSM area");
ABSL_FLAG(int, sessions, 4, "record: number of drives");
ABSL_FLAG(uint64_t, seed, 1, "record: seed of the world and the drives");
ABSL_FLAG(double, km_per_session, 2.0, "record: route length per drive, km");
ABSL_FLAG(double, gps_sigma, 1.5, "record: per-axis sigma of the GPS bias, metres");
ABSL_FLAG(int, fleet, 0, "record: vehicles the drives are dealt to (0: one per drive)");
ABSL_FLAG(double, keyframe_spacing_m, -1, "record: a keyframe every this many metres (default: the recorder's)");
ABSL_FLAG(double, contour_range_m, -1, "record: contours uploaded of ground up to this far ahead, m (0: all; default: the recorder's)");
ABSL_FLAG(double, ground_contour_range_m, -1,
          "record: contours the frontend registers on the ground, up to this far ahead, m (0: all; default: the recorder's)");
ABSL_FLAG(double, contour_epsilon_px, -1, "record: Douglas-Peucker tolerance of contours, px (default: the recorder's)");
ABSL_FLAG(int, min_landmark_observations, -1, "record: landmarks with fewer inlier observations are not uploaded (default: the recorder's)");
ABSL_FLAG(int, descriptor_bits, -1, "record: bits of each landmark descriptor uploaded, 64, 128, 192 or 256 (default: the recorder's)");
ABSL_FLAG(bool, ground_scale, true,
          "record: the odometer's scale from the markings' ground motion between keyframes (else from GPS alone)");
ABSL_FLAG(bool, estimate_body_pitch, true,
          "record: estimate each drive's body pitch against the road before the ground scale and the submaps (else level)");
ABSL_FLAG(double, body_pitch_sigma_mrad, 0.0,
          "record: sigma of each drive's static body pitch against the road (load), mrad (0: none)");
ABSL_FLAG(int, threads, 2, "record: drives recorded in parallel");
ABSL_FLAG(std::string, out, "", "record: output directory");
ABSL_FLAG(std::string, target, "127.0.0.1:50051", "replay: ingest service host:port");
ABSL_FLAG(int, vehicles, 4, "replay: vehicles uploading at once");
ABSL_FLAG(double, rate, 0.0, "replay: most submaps per second per vehicle (0: unlimited)");
ABSL_FLAG(std::string, token_secret_file, "", "replay: secret the vehicle tokens are issued from");
ABSL_FLAG(std::string, shard, "0/1", "replay: I/N, only the vehicles whose index (in id order) modulo N is I");
ABSL_FLAG(std::string, tls_ca_file, "", "replay: PEM certificate authority of the ingest service's TLS certificate (TLS when set)");

namespace semedge::vehicle_sim {
namespace {

int Record() {
  WorldSpec spec;
  spec.seed = absl::GetFlag(FLAGS_seed);
  if (!absl::GetFlag(FLAGS_osm).empty() || absl::GetFlag(FLAGS_world) == "osm") {
    spec.kind = "osm";
    spec.osm_path = absl::GetFlag(FLAGS_osm);
    if (spec.osm_path.empty()) {
      std::cerr << "record: --world osm needs --osm FILE\n";
      return 2;
    }
  } else if (absl::GetFlag(FLAGS_world) != "builtin") {
    std::cerr << "record: --world must be builtin or osm\n";
    return 2;
  }
  if (!absl::GetFlag(FLAGS_bbox).empty()) {
    if (absl::Status parsed = spec.ParseBbox(absl::GetFlag(FLAGS_bbox)); !parsed.ok()) {
      std::cerr << "record: " << parsed.message() << "\n";
      return 2;
    }
  }
  if (absl::GetFlag(FLAGS_out).empty()) {
    std::cerr << "record: --out DIR is required\n";
    return 2;
  }
  std::fprintf(stderr, "record: building the %s world...\n", spec.kind.c_str());
  absl::StatusOr<World> world = BuildWorld(spec);
  if (!world.ok()) {
    std::cerr << "record: " << world.status().message() << "\n";
    return 1;
  }
  Recorder::Options options;
  options.sessions = absl::GetFlag(FLAGS_sessions);
  options.seed = absl::GetFlag(FLAGS_seed);
  options.km_per_session = absl::GetFlag(FLAGS_km_per_session);
  options.gps.sigma_bias_m = absl::GetFlag(FLAGS_gps_sigma);
  options.fleet_size = absl::GetFlag(FLAGS_fleet);
  options.threads = absl::GetFlag(FLAGS_threads);
  if (absl::GetFlag(FLAGS_keyframe_spacing_m) >= 0) options.keyframe_spacing_m = absl::GetFlag(FLAGS_keyframe_spacing_m);
  if (absl::GetFlag(FLAGS_contour_range_m) >= 0) options.contour_range_m = absl::GetFlag(FLAGS_contour_range_m);
  if (absl::GetFlag(FLAGS_ground_contour_range_m) >= 0) {
    options.ground_contour_range_m = absl::GetFlag(FLAGS_ground_contour_range_m);
  }
  options.ground_scale = absl::GetFlag(FLAGS_ground_scale);
  options.estimate_body_pitch = absl::GetFlag(FLAGS_estimate_body_pitch);
  options.drive.body_pitch_sigma_rad = 1e-3 * absl::GetFlag(FLAGS_body_pitch_sigma_mrad);
  if (absl::GetFlag(FLAGS_min_landmark_observations) >= 0) {
    options.min_landmark_observations = absl::GetFlag(FLAGS_min_landmark_observations);
  }
  if (absl::GetFlag(FLAGS_descriptor_bits) >= 0) options.descriptor_bits = absl::GetFlag(FLAGS_descriptor_bits);
  if (absl::GetFlag(FLAGS_contour_epsilon_px) >= 0) {
    options.contours.simplify_epsilon_px = absl::GetFlag(FLAGS_contour_epsilon_px);
  }
  absl::StatusOr<RecordSummary> summary = Recorder(options).Record(spec, *world, absl::GetFlag(FLAGS_out));
  if (!summary.ok()) {
    std::cerr << "record: " << summary.status().message() << "\n";
    return 1;
  }
  std::cout << summary->BriefReport() << "\nwritten: " << absl::GetFlag(FLAGS_out) << "\n";
  return 0;
}

int Replay(const std::string& dir) {
  absl::StatusOr<std::vector<RecordedSubmap>> submaps = ListRecordedSubmaps(dir);
  if (!submaps.ok()) {
    std::cerr << "replay: " << submaps.status().message() << "\n";
    return 2;
  }
  FleetReplayer::Options options;
  options.target = absl::GetFlag(FLAGS_target);
  options.vehicles = absl::GetFlag(FLAGS_vehicles);
  options.rate = absl::GetFlag(FLAGS_rate);
  const std::vector<std::string> shard = absl::StrSplit(absl::GetFlag(FLAGS_shard), '/');
  if (shard.size() != 2 || !absl::SimpleAtoi(shard[0], &options.shard_index) ||
      !absl::SimpleAtoi(shard[1], &options.shard_count)) {
    std::cerr << "replay: --shard: '" << absl::GetFlag(FLAGS_shard) << "' is not I/N\n";
    return 2;
  }
  absl::StatusOr<std::string> secret = auth::ReadSecretFile(absl::GetFlag(FLAGS_token_secret_file));
  if (!secret.ok()) {
    std::cerr << "replay: --token_secret_file: " << secret.status().message() << "\n";
    return 2;
  }
  options.token_secret = *secret;
  if (const std::string ca = absl::GetFlag(FLAGS_tls_ca_file); !ca.empty()) {
    absl::StatusOr<std::shared_ptr<grpc::ChannelCredentials>> credentials = auth::TlsChannelCredentials(ca);
    if (!credentials.ok()) {
      std::cerr << "replay: --tls_ca_file: " << credentials.status().message() << "\n";
      return 2;
    }
    options.credentials = *credentials;
  }
  absl::StatusOr<ReplaySummary> summary = FleetReplayer(options).Replay(*submaps);
  if (!summary.ok()) {
    std::cerr << "replay: " << summary.status().message() << "\n";
    return 2;
  }
  std::cout << summary->BriefReport() << "\n";
  return summary->rejected == 0 ? 0 : 1;
}

}  // namespace
}  // namespace semedge::vehicle_sim

int main(int argc, char** argv) {
  absl::SetProgramUsageMessage(
      "semedge-vehicle-sim record|replay: records simulated drives, replays them into semedge-ingest");
  semedge::util::AcceptDashedFlags(argc, argv);
  std::vector<char*> args = absl::ParseCommandLine(argc, argv);
  if (args.size() >= 2 && std::string(args[1]) == "record") return semedge::vehicle_sim::Record();
  if (args.size() == 3 && std::string(args[1]) == "replay") return semedge::vehicle_sim::Replay(args[2]);
  std::cerr << "usage: semedge-vehicle-sim record --out DIR [...] | replay DIR --target HOST:PORT [...]\n";
  return 2;
}
