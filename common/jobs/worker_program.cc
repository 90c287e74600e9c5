#include "common/jobs/worker_program.h"

#include <signal.h>
#include <unistd.h>

#include "absl/strings/str_cat.h"
#include "common/db/migrations.h"
#include "common/jobs/job_queue.h"
#include "common/util/logging.h"

namespace semedge::jobs {

int RunWorkerProgram(WorkerProgram program, const MakeHandler& make_handler, std::shared_ptr<spdlog::logger> logger) {
  if (program.db_url.empty()) {
    logger->error("config_error error=\"no database: pass --db_url or set SEMEDGE_DB_URL\"");
    return 2;
  }
  if (program.worker.worker_id.empty()) {
    char host[256] = {0};
    gethostname(host, sizeof(host) - 1);
    program.worker.worker_id = absl::StrCat(program.name, "-", host, "-", getpid());
  }
  if (absl::Status valid = program.worker.Validate(); !valid.ok()) {
    logger->error("config_error error=\"{}\"", valid.message());
    return 2;
  }

  sigset_t stop_signals;
  sigemptyset(&stop_signals);
  sigaddset(&stop_signals, SIGINT);
  sigaddset(&stop_signals, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &stop_signals, nullptr);

  absl::StatusOr<db::MigrationSummary> schema = db::AwaitSchemaLogged(program.db_url, program.db_wait, *logger);
  if (!schema.ok()) return 1;

  db::ConnectionPool pool(program.db_url, program.db_connections);
  JobQueue queue(JobQueue::Options(), &pool);
  Worker worker(program.worker, &queue, make_handler(&pool), logger);
  if (absl::Status started = worker.Start(); !started.ok()) {
    logger->error("start_error error=\"{}\"", started.message());
    return 1;
  }
  logger->info("worker_started kind={} worker_id={} schema_version={} lease_ms={}", JobKindName(program.worker.kind),
               program.worker.worker_id, schema->schema_version, program.worker.lease.count());

  int signal_number = 0;
  sigwait(&stop_signals, &signal_number);
  logger->info("shutdown_requested signal={}", signal_number);
  const WorkerSummary summary = worker.Stop(Worker::StopMode::kFinish);
  logger->info("worker_stopped {}", summary.BriefReport());
  return 0;
}

}  // namespace semedge::jobs
