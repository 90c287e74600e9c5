// semedge-reconstruct: the reconstruct worker. Claims reconstruct jobs (one processing tile
// each; the merge worker enqueues them), reconstructs the tile's 3D edges from its aligned
// keyframes and publishes them as the tile's new map version in one transaction. Run any
// number at once; a job whose worker dies is taken again when its lease runs out, and a
// worker whose lease was taken cannot publish.
//
//   semedge-reconstruct --db_url postgresql://... [--worker_id reconstruct-1] [--lease_s 30]
//
// Every flag falls back to an environment variable: SEMEDGE_DB_URL, SEMEDGE_WORKER_ID,
// SEMEDGE_LOG_LEVEL. SIGTERM or SIGINT: finish the current job, then exit.

#include <chrono>
#include <memory>
#include <string>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/flags/usage.h"
#include "common/jobs/worker_program.h"
#include "common/util/env.h"
#include "common/util/logging.h"
#include "services/reconstruct/tile_reconstructor.h"

ABSL_FLAG(std::string, db_url, "", "PostgreSQL connection string or URL");
ABSL_FLAG(std::string, worker_id, "", "this worker's name in the job leases (default reconstruct-HOST-PID)");
ABSL_FLAG(int, lease_s, 30, "lease of a claimed job: how long a dead worker's job waits, seconds");
ABSL_FLAG(int, poll_ms, 2000, "claim attempt without a notification, ms");
ABSL_FLAG(double, margin_m, 40.0, "submaps this close to a tile are loaded for it, metres");
ABSL_FLAG(bool, refine, true, "refine the fused edges against the observed contours");
ABSL_FLAG(int, db_wait_s, 120, "how long to wait for the database at start-up, seconds");
ABSL_FLAG(std::string, log_level, "", "trace, debug, info, warn or error (default info)");

int main(int argc, char** argv) {
  absl::SetProgramUsageMessage("semedge-reconstruct: reconstructs and publishes the map edges of each tile");
  absl::ParseCommandLine(argc, argv);
  using semedge::util::FlagOrEnv;
  auto logger = semedge::util::MakeServiceLogger(
      "reconstruct", FlagOrEnv(absl::GetFlag(FLAGS_log_level), "SEMEDGE_LOG_LEVEL", "info"));

  semedge::jobs::WorkerProgram program;
  program.name = "reconstruct";
  program.db_url = FlagOrEnv(absl::GetFlag(FLAGS_db_url), "SEMEDGE_DB_URL", "");
  program.db_wait = std::chrono::seconds(absl::GetFlag(FLAGS_db_wait_s));
  program.worker.kind = semedge::jobs::JobKind::kReconstruct;
  program.worker.worker_id = FlagOrEnv(absl::GetFlag(FLAGS_worker_id), "SEMEDGE_WORKER_ID", "");
  program.worker.lease = std::chrono::seconds(absl::GetFlag(FLAGS_lease_s));
  program.worker.poll_interval = std::chrono::milliseconds(absl::GetFlag(FLAGS_poll_ms));

  semedge::reconstruct::TileReconstructor::Options options;
  options.margin_m = absl::GetFlag(FLAGS_margin_m);
  options.reconstruct.refine = absl::GetFlag(FLAGS_refine);
  if (absl::Status valid = options.Validate(); !valid.ok()) {
    logger->error("config_error error=\"{}\"", valid.message());
    return 2;
  }
  std::unique_ptr<semedge::reconstruct::TileReconstructor> reconstructor;
  return semedge::jobs::RunWorkerProgram(
      program,
      [&](semedge::db::ConnectionPool* pool) -> semedge::jobs::JobHandler {
        reconstructor = std::make_unique<semedge::reconstruct::TileReconstructor>(options, pool, logger);
        return [&](const semedge::jobs::Job& job, const semedge::jobs::JobControl& control) {
          return reconstructor->Run(job, control);
        };
      },
      logger);
}
