#pragma once

// The main loop of a worker program (semedge-merge, semedge-reconstruct): waits for the
// database and its schema, runs a jobs::Worker with the program's handler until SIGTERM or
// SIGINT, then finishes the current job and exits.
//
//   WorkerProgram program;
//   program.name = "merge";
//   program.worker.kind = JobKind::kMerge;
//   program.db_url = url;
//   return RunWorkerProgram(program, [&](db::ConnectionPool* pool) -> JobHandler { ... }, logger);

#include <chrono>
#include <functional>
#include <memory>
#include <string>

#include "common/db/connection.h"
#include "common/jobs/worker.h"
#include "spdlog/logger.h"

namespace semedge::jobs {

struct WorkerProgram {
  // "merge": the default worker id is NAME-HOST-PID.
  std::string name;
  std::string db_url;
  // worker_id may be left empty.
  Worker::Options worker;
  // How long to wait for the database at start-up.
  std::chrono::seconds db_wait{120};
  // Connections of the program's pool (the handler's reads, the queue's claims and writes).
  int db_connections = 3;
};

// The handler of the program's jobs, made once the database is there; its pool outlives it.
using MakeHandler = std::function<JobHandler(db::ConnectionPool* pool)>;

// Blocks SIGTERM and SIGINT in every thread (call it before starting threads), runs the
// worker until one arrives and returns the exit code: 0 after a clean stop, 1 when the
// database cannot be reached or the worker cannot start, 2 for invalid options.
int RunWorkerProgram(WorkerProgram program, const MakeHandler& make_handler, std::shared_ptr<spdlog::logger> logger);

}  // namespace semedge::jobs
