#pragma once

#include <chrono>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/db/connection.h"
#include "common/geo/tile_math.h"

namespace semedge::jobs {

// The channel on which ingest and the queue announce claimable jobs; the payload is the kind.
inline constexpr char kJobsChannel[] = "semedge_jobs";

// The job kinds of the schema (deploy/migrations/0001_init.sql, jobs.kind).
enum class JobKind { kMerge, kReconstruct };

// "merge", "reconstruct": the names in the jobs table and in notifications.
std::string_view JobKindName(JobKind kind);
absl::StatusOr<JobKind> ParseJobKind(std::string_view name);

// A claimed job: what a worker needs to do the work, and the lease it must prove it still
// holds when it reports back. Each claim increments `attempt`; together with `worker_id` it is
// the fencing token, so a worker whose lease expired and was taken again (even by a worker of
// the same id) is refused.
struct Job {
  int64_t job_id = 0;
  JobKind kind = JobKind::kMerge;
  geo::TileKey tile;
  // This claim's number, 1 for the first.
  int attempt = 0;
  int max_attempts = 0;
  std::string worker_id;
  // Why the previous attempt ended; empty on a first attempt.
  std::string previous_error;
};

// A job that ran out of attempts and was set aside (state failed) with its last error.
struct ParkedJob {
  int64_t job_id = 0;
  geo::TileKey tile;
  int attempts = 0;
  std::string error;
};

struct ClaimResult {
  // Empty when nothing of the kind is claimable now.
  std::optional<Job> job;
  // Jobs found exhausted on the way (their last worker died on the last attempt).
  std::vector<ParkedJob> parked;
  // Errors of earlier tries of this claim, each tried again on a fresh connection: a
  // serialization failure, a race on the one-running index, a lost connection. A try whose
  // connection was lost after its commit took a job that nobody then renews: another worker
  // takes it once its lease has run out.
  std::vector<std::string> retried_errors;
};

enum class FailOutcome {
  kRetry,   // claimable again after the retry backoff
  kParked,  // attempts exhausted: state failed, the error kept
};

// The status of a call whose job's lease is no longer this worker's: the job was taken again
// after the lease expired, or already finished. The worker must drop its results.
absl::Status LeaseLostError(const Job& job);
bool IsLeaseLost(const absl::Status& status);

// The work queue of the merge and reconstruct workers, in PostgreSQL (table jobs). Claims take
// the oldest claimable job of a kind with FOR UPDATE SKIP LOCKED: a pending job, or a running
// one whose lease expired (its worker died). A tile is held by at most one running job per kind
// (also enforced by the index jobs_one_running): a newer job for a held tile waits until the
// running one ends, so two workers never work on one tile at once. Lease times are the
// database's clock, so workers' clocks need not agree.
//
//   db::ConnectionPool pool(url, 4);
//   JobQueue queue(JobQueue::Options(), &pool);
//   SEMEDGE_ASSIGN_OR_RETURN(ClaimResult claim, queue.Claim(JobKind::kMerge, "merge-1", 30s));
//   if (!claim.job) return;  // nothing to do; wait for a notification
//   ... work, calling queue.Heartbeat(*claim.job, 30s) every 10 s ...
//   absl::Status done = queue.Complete(*claim.job, [&](db::Connection& conn) {
//     return WritePoses(conn, poses);  // committed together with the job's state, or not at all
//   }, JobQueue::CompleteOptions{JobKind::kReconstruct});
//   if (!done.ok() && !IsLeaseLost(done)) queue.Fail(*claim.job, done.ToString());
class JobQueue {
 public:
  struct Options {
    // Wait before the first retry of a failed job, ms; doubled with each further attempt.
    std::chrono::milliseconds retry_backoff{1000};
    // Longest wait before a retry, ms.
    std::chrono::milliseconds max_retry_backoff{60000};
    // Exhausted jobs parked by one Claim at most; the rest are left to the next call.
    int max_parked_per_claim = 32;

    absl::Status Validate() const;
  };

  // Runs a worker's writes inside the transaction that marks its job done.
  using WriteResults = std::function<absl::Status(db::Connection& conn)>;

  struct CompleteOptions {
    // A job to enqueue for the same tile in the same transaction (e.g. reconstruct after
    // merge); it joins the tile's pending job of that kind if there is one.
    std::optional<JobKind> follow_up;
  };

  // `pool` outlives the queue. Options are checked with Validate() by the caller.
  JobQueue(Options options, db::ConnectionPool* pool);

  // Claims the oldest claimable job of `kind` for `worker_id` (unique per worker, e.g.
  // host:pid) and leases it for `lease` from now. Exhausted jobs met on the way are parked.
  absl::StatusOr<ClaimResult> Claim(JobKind kind,
                                    std::string_view worker_id,
                                    std::chrono::milliseconds lease);

  // Extends the lease to `lease` from now; LeaseLostError when it is no longer this worker's.
  // A lease that expired but was not taken again is still the worker's.
  absl::Status Heartbeat(const Job& job, std::chrono::milliseconds lease);

  // Publishes the job's results: in one transaction, checks (and locks) the lease, runs
  // `write_results` (may be empty) on the transaction's connection, marks the job done and
  // enqueues the follow-up. LeaseLostError if the lease was lost: nothing is written. An error
  // of `write_results` or of the commit rolls everything back and is returned; the job stays
  // leased, for the caller to Fail.
  absl::Status Complete(const Job& job,
                        const WriteResults& write_results,
                        const CompleteOptions& options = CompleteOptions());

  // Ends the attempt with `error`: the job is claimable again after the retry backoff, or is
  // parked (state failed) if it reached max_attempts. The error text is kept in last_error.
  absl::StatusOr<FailOutcome> Fail(const Job& job, std::string_view error);

  // Gives the job back without counting the attempt (a worker stopping mid-job): claimable
  // again at once.
  absl::Status Release(const Job& job);

  // Enqueues a job of `kind` for `tile` (the tiles row must exist) and notifies the workers,
  // on `conn` as it is: inside the caller's transaction, or on its own. False if the tile had
  // a pending job of that kind already, which then covers this request too.
  static absl::StatusOr<bool> Enqueue(db::Connection& conn, JobKind kind, const geo::TileKey& tile);
  // The same on a pooled connection.
  absl::StatusOr<bool> Enqueue(JobKind kind, const geo::TileKey& tile);

  db::ConnectionPool* pool() const { return pool_; }

 private:
  absl::StatusOr<ClaimResult> ClaimOnce(JobKind kind,
                                        std::string_view worker_id,
                                        std::chrono::milliseconds lease);
  absl::StatusOr<FailOutcome> EndAttempt(const Job& job, std::optional<std::string_view> error);
  std::chrono::milliseconds RetryBackoff(int attempt) const;

  const Options options_;
  db::ConnectionPool* const pool_;
};

}  // namespace semedge::jobs
