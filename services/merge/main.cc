// semedge-merge: the merge worker. Claims merge jobs (one processing tile each), co-registers
// the tile's sessions and stores its aligned keyframe poses together with the tile's
// reconstruct job. Run any number at once; a job whose worker dies is taken again when its
// lease runs out.
//
//   semedge-merge --db_url postgresql://... [--worker_id merge-1] [--lease_s 30]
//
// Every flag falls back to an environment variable: SEMEDGE_DB_URL, SEMEDGE_WORKER_ID,
// SEMEDGE_LOG_LEVEL. SIGTERM or SIGINT: finish the current job, then exit.

#include <signal.h>
#include <unistd.h>

#include <chrono>
#include <string>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/flags/usage.h"
#include "absl/strings/str_cat.h"
#include "common/db/connection.h"
#include "common/db/migrations.h"
#include "common/jobs/job_queue.h"
#include "common/jobs/worker.h"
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

  const std::string db_url = FlagOrEnv(absl::GetFlag(FLAGS_db_url), "SEMEDGE_DB_URL", "");
  if (db_url.empty()) {
    logger->error("config_error error=\"no database: pass --db_url or set SEMEDGE_DB_URL\"");
    return 2;
  }
  char host[256] = {0};
  gethostname(host, sizeof(host) - 1);
  semedge::jobs::Worker::Options worker_options;
  worker_options.kind = semedge::jobs::JobKind::kMerge;
  worker_options.worker_id =
      FlagOrEnv(absl::GetFlag(FLAGS_worker_id), "SEMEDGE_WORKER_ID", absl::StrCat("merge-", host, "-", getpid()));
  worker_options.lease = std::chrono::seconds(absl::GetFlag(FLAGS_lease_s));
  worker_options.poll_interval = std::chrono::milliseconds(absl::GetFlag(FLAGS_poll_ms));
  semedge::merge::TileMerger::Options merger_options;
  merger_options.margin_m = absl::GetFlag(FLAGS_margin_m);
  merger_options.warm_start = absl::GetFlag(FLAGS_warm_start);
  merger_options.merge.hold_warm_started = absl::GetFlag(FLAGS_hold_warm_started);
  for (const absl::Status& status : {worker_options.Validate(), merger_options.Validate()}) {
    if (!status.ok()) {
      logger->error("config_error error=\"{}\"", status.message());
      return 2;
    }
  }

  sigset_t stop_signals;
  sigemptyset(&stop_signals);
  sigaddset(&stop_signals, SIGINT);
  sigaddset(&stop_signals, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &stop_signals, nullptr);

  absl::StatusOr<semedge::db::MigrationSummary> schema = semedge::db::AwaitSchema(
      db_url, std::chrono::seconds(absl::GetFlag(FLAGS_db_wait_s)),
      [&](const absl::Status& status) { logger->warn("database_waiting error=\"{}\"", status.message()); });
  if (!schema.ok()) {
    logger->error("database_error error=\"{}\"", schema.status().message());
    return 1;
  }

  // One connection for the merge's reads, one for the queue's claims, heartbeats and writes.
  semedge::db::ConnectionPool pool(db_url, 3);
  semedge::jobs::JobQueue queue(semedge::jobs::JobQueue::Options(), &pool);
  semedge::merge::TileMerger merger(merger_options, &pool, logger);
  semedge::jobs::Worker worker(
      worker_options, &queue,
      [&](const semedge::jobs::Job& job, const semedge::jobs::JobControl& control) { return merger.Run(job, control); },
      logger);
  if (absl::Status started = worker.Start(); !started.ok()) {
    logger->error("start_error error=\"{}\"", started.message());
    return 1;
  }
  logger->info("worker_started worker_id={} schema_version={} lease_s={} margin_m={}", worker_options.worker_id,
               schema->schema_version, absl::GetFlag(FLAGS_lease_s), merger_options.margin_m);

  int signal_number = 0;
  sigwait(&stop_signals, &signal_number);
  logger->info("shutdown_requested signal={}", signal_number);
  const semedge::jobs::WorkerSummary summary = worker.Stop(semedge::jobs::Worker::StopMode::kFinish);
  logger->info("worker_stopped {}", summary.BriefReport());
  return 0;
}
