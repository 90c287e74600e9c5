// semedge-merge: the merge worker. Claims merge jobs (one processing tile each), co-registers
// the tile's sessions and stores its aligned keyframe poses together with the tile's
// reconstruct job. Run any number at once; a job whose worker dies is taken again when its
// lease runs out.
//
//   semedge-merge --db_url postgresql://... [--worker_id merge-1] [--lease_s 30]
//
// Every flag falls back to an environment variable: SEMEDGE_DB_URL, SEMEDGE_WORKER_ID,
// SEMEDGE_LOG_LEVEL. SIGTERM or SIGINT: finish the current job, then exit.

#include <chrono>
#include <string>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/flags/usage.h"
#include "common/jobs/worker_program.h"
#include "common/util/env.h"
#include "common/util/logging.h"
#include "services/merge/tile_merger.h"

ABSL_FLAG(std::string, db_url, "", "PostgreSQL connection string or URL");
ABSL_FLAG(std::string, worker_id, "", "this worker's name in the job leases (default merge-HOST-PID)");
ABSL_FLAG(int, lease_s, 30, "lease of a claimed job: how long a dead worker's job waits, seconds");
ABSL_FLAG(int, poll_ms, 2000, "claim attempt without a notification, ms");
ABSL_FLAG(double, margin_m, 40.0, "submaps and keyframes this close to a tile join its merge, metres");
ABSL_FLAG(bool, warm_start, true, "start each merge from the tile's previous poses");
ABSL_FLAG(bool, hold_warm_started, false,
          "keep the previous poses fixed and solve only for new keyframes (faster, less exact)");
ABSL_FLAG(int, db_wait_s, 120, "how long to wait for the database at start-up, seconds");
ABSL_FLAG(std::string, log_level, "", "trace, debug, info, warn or error (default info)");

int main(int argc, char** argv) {
  absl::SetProgramUsageMessage("semedge-merge: co-registers the sessions of each processing tile");
  absl::ParseCommandLine(argc, argv);
  using semedge::util::FlagOrEnv;
  auto logger = semedge::util::MakeServiceLogger(
      "merge", FlagOrEnv(absl::GetFlag(FLAGS_log_level), "SEMEDGE_LOG_LEVEL", "info"));

  semedge::jobs::WorkerProgram program;
  program.name = "merge";
  program.db_url = FlagOrEnv(absl::GetFlag(FLAGS_db_url), "SEMEDGE_DB_URL", "");
  program.db_wait = std::chrono::seconds(absl::GetFlag(FLAGS_db_wait_s));
  program.worker.kind = semedge::jobs::JobKind::kMerge;
  program.worker.worker_id = FlagOrEnv(absl::GetFlag(FLAGS_worker_id), "SEMEDGE_WORKER_ID", "");
  program.worker.lease = std::chrono::seconds(absl::GetFlag(FLAGS_lease_s));
  program.worker.poll_interval = std::chrono::milliseconds(absl::GetFlag(FLAGS_poll_ms));

  semedge::merge::TileMerger::Options options;
  options.margin_m = absl::GetFlag(FLAGS_margin_m);
  options.warm_start = absl::GetFlag(FLAGS_warm_start);
  options.merge.hold_warm_started = absl::GetFlag(FLAGS_hold_warm_started);
  if (absl::Status valid = options.Validate(); !valid.ok()) {
    logger->error("config_error error=\"{}\"", valid.message());
    return 2;
  }
  std::unique_ptr<semedge::merge::TileMerger> merger;
  return semedge::jobs::RunWorkerProgram(
      program,
      [&](semedge::db::ConnectionPool* pool) -> semedge::jobs::JobHandler {
        merger = std::make_unique<semedge::merge::TileMerger>(options, pool, logger);
        return [&](const semedge::jobs::Job& job, const semedge::jobs::JobControl& control) {
          return merger->Run(job, control);
        };
      },
      logger);
}
