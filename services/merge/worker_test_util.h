#pragma once

// Helpers of the worker tests against a real PostGIS: storing recorded drives as uploads
// would, waiting for jobs, and killing a worker process while it holds a job.

#include <chrono>
#include <set>
#include <string>

#include "absl/status/statusor.h"
#include "common/db/connection.h"
#include "common/geo/tile_math.h"
#include "tools/eval/scenario/service_process.h"

namespace semedge::merge::testing {

// Stores every *.submap file under `dir` through the ingest core (as an upload would: the
// submap, its footprint, tile memberships and merge jobs); returns the tiles that got a job.
absl::StatusOr<std::set<geo::TileKey>> IngestRecordedSubmaps(db::ConnectionPool* pool, const std::string& dir);

// Jobs matching `where` (an SQL condition on the jobs table); -1 after a database error.
int64_t CountJobs(db::Connection& conn, const std::string& where);

// Waits until no job of `kind` ("merge", "reconstruct") is pending or running; false on
// timeout.
bool WaitForJobs(db::Connection& conn, const std::string& kind, std::chrono::seconds timeout);

// Waits until the worker named `owner` holds a running job of `kind`, then kills its
// process with SIGKILL at once; returns the job's id. DEADLINE_EXCEEDED if it never held one.
absl::StatusOr<int64_t> KillWhileHoldingJob(db::Connection& conn,
                                            const std::string& kind,
                                            const std::string& owner,
                                            eval::ServiceProcess* process,
                                            std::chrono::seconds timeout);

}  // namespace semedge::merge::testing
