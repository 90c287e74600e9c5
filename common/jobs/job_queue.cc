#include "common/jobs/job_queue.h"

#include <algorithm>
#include <exception>
#include <utility>

#include "absl/strings/cord.h"
#include "absl/strings/str_cat.h"
#include "common/util/status_macros.h"

namespace semedge::jobs {
namespace {

// Marks the statuses of LeaseLostError, so that a worker's own FAILED_PRECONDITION is not
// mistaken for a lost lease.
constexpr char kLeaseLostPayload[] = "type.semedge.dev/jobs.LeaseLost";

// Tries of one queue transaction: a serialization failure or deadlock (ABORTED), a race on
// the one-pending/one-running indexes (ALREADY_EXISTS) or a pooled connection that died with a
// database restart (UNAVAILABLE) is worth another try on a fresh connection.
constexpr int kTransactionTries = 3;

// Columns of a fenced lookup: the job is running under this very claim.
constexpr char kFence[] = "job_id = $1 AND state = 'running' AND lease_owner = $2 AND attempts = $3";

db::Param Int(int64_t value) { return db::Param::Text(absl::StrCat(value)); }
db::Param Text(std::string_view text) { return db::Param::Text(std::string(text)); }
db::Param TextOrNull(std::string_view text) { return text.empty() ? db::Param::Null() : Text(text); }

std::vector<db::Param> FenceParams(const Job& job) {
  return {Int(job.job_id), Text(job.worker_id), Int(job.attempt)};
}

// Tile columns $first..$first+3 of `kind` and `tile`.
std::vector<db::Param> KindAndTile(JobKind kind, const geo::TileKey& tile) {
  return {Text(JobKindName(kind)), Int(tile.z), Int(tile.x), Int(tile.y)};
}

const absl::Status& StatusOf(const absl::Status& status) { return status; }
template <typename T>
absl::Status StatusOf(const absl::StatusOr<T>& status_or) {
  return status_or.status();
}

bool WorthRetrying(const absl::Status& status) {
  return status.code() == absl::StatusCode::kAborted || status.code() == absl::StatusCode::kAlreadyExists ||
         status.code() == absl::StatusCode::kUnavailable;
}

// Runs `fn` again while it fails with an error worth retrying; the errors it tried again go
// to `retried_errors` where given.
template <typename Fn>
auto WithRetries(Fn fn, std::vector<std::string>* retried_errors = nullptr) -> decltype(fn()) {
  auto result = fn();
  for (int i = 1; i < kTransactionTries && WorthRetrying(StatusOf(result)); ++i) {
    if (retried_errors != nullptr) retried_errors->push_back(StatusOf(result).ToString());
    result = fn();
  }
  return result;
}

// A pooled connection that died with a database restart fails at BEGIN, before anything ran:
// then one more try on a fresh one (the pool drops the dead one).
absl::StatusOr<db::ConnectionPool::Lease> BeginOnLiveConnection(db::ConnectionPool& pool) {
  for (int tries = 1;; ++tries) {
    SEMEDGE_ASSIGN_OR_RETURN(db::ConnectionPool::Lease conn, pool.Acquire());
    absl::Status begun = conn->ExecScript("BEGIN");
    if (begun.ok()) return conn;
    if (begun.code() != absl::StatusCode::kUnavailable || tries >= 2) return begun;
  }
}

absl::Status Notify(db::Connection& conn, JobKind kind) {
  return conn.Exec("SELECT pg_notify($1, $2)", {Text(kJobsChannel), Text(JobKindName(kind))}).status();
}

// Wakes the workers of `kind` if the tile has a pending job of that kind, which the end of a
// running one has just made claimable.
absl::Status NotifyIfWaiting(db::Connection& conn, JobKind kind, const geo::TileKey& tile) {
  std::vector<db::Param> params = KindAndTile(kind, tile);
  params.push_back(Text(kJobsChannel));
  return conn
      .Exec("SELECT pg_notify($5, $1) FROM jobs "
            "WHERE kind = $1 AND z = $2 AND x = $3 AND y = $4 AND state = 'pending' LIMIT 1",
            params)
      .status();
}

}  // namespace

std::string_view JobKindName(JobKind kind) {
  switch (kind) {
    case JobKind::kMerge:
      return "merge";
    case JobKind::kReconstruct:
      return "reconstruct";
  }
  return "unknown";
}

absl::StatusOr<JobKind> ParseJobKind(std::string_view name) {
  if (name == "merge") return JobKind::kMerge;
  if (name == "reconstruct") return JobKind::kReconstruct;
  return absl::InvalidArgumentError(absl::StrCat("job kind: '", std::string(name), "', need merge or reconstruct"));
}

absl::Status LeaseLostError(const Job& job) {
  absl::Status status = absl::FailedPreconditionError(
      absl::StrCat("job ", job.job_id, " (", std::string(JobKindName(job.kind)), " ", job.tile.ToString(),
                   "): lease of ", job.worker_id, " for attempt ", job.attempt, " is lost"));
  status.SetPayload(kLeaseLostPayload, absl::Cord("1"));
  return status;
}

bool IsLeaseLost(const absl::Status& status) {
  return status.code() == absl::StatusCode::kFailedPrecondition && status.GetPayload(kLeaseLostPayload).has_value();
}

absl::Status JobQueue::Options::Validate() const {
  if (retry_backoff.count() < 0) return absl::InvalidArgumentError("retry_backoff: must not be negative");
  if (max_retry_backoff < retry_backoff) {
    return absl::InvalidArgumentError("max_retry_backoff: must be at least retry_backoff");
  }
  if (max_parked_per_claim < 1) return absl::InvalidArgumentError("max_parked_per_claim: must be positive");
  return absl::OkStatus();
}

JobQueue::JobQueue(Options options, db::ConnectionPool* pool) : options_(std::move(options)), pool_(pool) {}

std::chrono::milliseconds JobQueue::RetryBackoff(int attempt) const {
  std::chrono::milliseconds backoff = options_.retry_backoff;
  for (int i = 1; i < attempt && backoff < options_.max_retry_backoff; ++i) backoff *= 2;
  return std::min(backoff, options_.max_retry_backoff);
}

absl::StatusOr<ClaimResult> JobQueue::Claim(JobKind kind,
                                            std::string_view worker_id,
                                            std::chrono::milliseconds lease) {
  if (worker_id.empty()) return absl::InvalidArgumentError("worker_id: must not be empty");
  if (lease.count() <= 0) return absl::InvalidArgumentError("lease: must be positive");
  std::vector<std::string> retried_errors;
  absl::StatusOr<ClaimResult> result =
      WithRetries([&] { return ClaimOnce(kind, worker_id, lease); }, &retried_errors);
  if (result.ok()) result->retried_errors = std::move(retried_errors);
  return result;
}

absl::StatusOr<ClaimResult> JobQueue::ClaimOnce(JobKind kind,
                                                std::string_view worker_id,
                                                std::chrono::milliseconds lease) {
  SEMEDGE_ASSIGN_OR_RETURN(db::ConnectionPool::Lease conn, pool_->Acquire());
  ClaimResult result;
  absl::Status status = db::InTransaction(*conn, [&]() -> absl::Status {
    while (true) {
      // The oldest job that nobody works on, of a tile that no other running job holds. A job
      // locked by a concurrent claim is skipped, not waited for; its tile then counts as held
      // by it. The one-pending index leaves one candidate per tile, so claims cannot race.
      SEMEDGE_ASSIGN_OR_RETURN(
          db::Result candidate,
          conn->Exec("SELECT j.job_id, j.z, j.x, j.y, j.state, j.attempts, j.max_attempts,"
                     " coalesce(j.lease_owner, ''), coalesce(j.last_error, '') "
                     "FROM jobs j "
                     "WHERE j.kind = $1 "
                     " AND ((j.state = 'pending' AND (j.not_before IS NULL OR j.not_before <= now()))"
                     "  OR (j.state = 'running' AND (j.lease_expires_at IS NULL OR j.lease_expires_at <= now())))"
                     " AND NOT EXISTS (SELECT 1 FROM jobs r WHERE r.kind = j.kind AND r.z = j.z AND r.x = j.x"
                     "  AND r.y = j.y AND r.state = 'running' AND r.job_id <> j.job_id) "
                     "ORDER BY j.created_at, j.job_id LIMIT 1 "
                     "FOR UPDATE OF j SKIP LOCKED",
                     {Text(JobKindName(kind))}));
      if (candidate.rows() == 0) return absl::OkStatus();
      const int64_t job_id = candidate.GetInt64(0, 0);
      const geo::TileKey tile{static_cast<int>(candidate.GetInt64(0, 1)), candidate.GetInt64(0, 2),
                              candidate.GetInt64(0, 3)};
      const bool expired = candidate.Get(0, 4) == "running";
      const int attempts = static_cast<int>(candidate.GetInt64(0, 5));
      const int max_attempts = static_cast<int>(candidate.GetInt64(0, 6));
      const std::string previous_owner(candidate.Get(0, 7));
      std::string error(candidate.Get(0, 8));
      // A running job whose owner is set was not given back: its worker stopped renewing.
      if (expired && !previous_owner.empty()) {
        error = absl::StrCat("lease of ", previous_owner, " expired during attempt ", attempts);
      }

      if (attempts >= max_attempts) {
        if (static_cast<int>(result.parked.size()) >= options_.max_parked_per_claim) return absl::OkStatus();
        if (error.empty()) error = "attempts exhausted";
        SEMEDGE_RETURN_IF_ERROR(
            conn->Exec("UPDATE jobs SET state = 'failed', lease_expires_at = NULL, not_before = NULL,"
                       " last_error = $2, updated_at = now() WHERE job_id = $1",
                       {Int(job_id), Text(error)})
                .status());
        result.parked.push_back(ParkedJob{job_id, tile, attempts, error});
        continue;  // the tile may have a pending job that is claimable now
      }

      SEMEDGE_ASSIGN_OR_RETURN(
          db::Result claimed,
          conn->Exec("UPDATE jobs SET state = 'running', attempts = attempts + 1, lease_owner = $2,"
                     " lease_expires_at = now() + $3::bigint * interval '1 millisecond', not_before = NULL,"
                     " last_error = $4, updated_at = now() "
                     "WHERE job_id = $1 RETURNING attempts, max_attempts",
                     {Int(job_id), Text(worker_id), Int(lease.count()), TextOrNull(error)}));
      Job job;
      job.job_id = job_id;
      job.kind = kind;
      job.tile = tile;
      job.attempt = static_cast<int>(claimed.GetInt64(0, 0));
      job.max_attempts = static_cast<int>(claimed.GetInt64(0, 1));
      job.worker_id = std::string(worker_id);
      job.previous_error = std::move(error);
      result.job = std::move(job);
      return absl::OkStatus();
    }
  });
  if (!status.ok()) return status;
  return result;
}

absl::Status JobQueue::Heartbeat(const Job& job, std::chrono::milliseconds lease) {
  if (lease.count() <= 0) return absl::InvalidArgumentError("lease: must be positive");
  std::vector<db::Param> params = FenceParams(job);
  params.push_back(Int(lease.count()));
  return WithRetries([&]() -> absl::Status {
    SEMEDGE_ASSIGN_OR_RETURN(db::ConnectionPool::Lease conn, pool_->Acquire());
    SEMEDGE_ASSIGN_OR_RETURN(
        db::Result renewed,
        conn->Exec(absl::StrCat("UPDATE jobs SET lease_expires_at = now() + $4::bigint * interval '1 millisecond',"
                                " updated_at = now() WHERE ",
                                kFence),
                   params));
    return renewed.AffectedRows() == 1 ? absl::OkStatus() : LeaseLostError(job);
  });
}

absl::Status JobQueue::Complete(const Job& job, const WriteResults& write_results, const CompleteOptions& options) {
  SEMEDGE_ASSIGN_OR_RETURN(db::ConnectionPool::Lease conn, BeginOnLiveConnection(*pool_));
  db::Connection& tx = *conn;

  absl::Status status = [&]() -> absl::Status {
    // The row lock keeps the job this worker's until commit: claims skip locked rows.
    SEMEDGE_ASSIGN_OR_RETURN(
        db::Result fenced,
        tx.Exec(absl::StrCat("SELECT 1 FROM jobs WHERE ", kFence, " FOR UPDATE"), FenceParams(job)));
    if (fenced.rows() != 1) return LeaseLostError(job);
    if (write_results) {
      absl::Status written;
      try {
        written = write_results(tx);
      } catch (const std::exception& e) {
        written = absl::InternalError(absl::StrCat("write_results threw: ", e.what()));
      }
      SEMEDGE_RETURN_IF_ERROR(written);
    }
    SEMEDGE_RETURN_IF_ERROR(
        tx.Exec("UPDATE jobs SET state = 'done', lease_expires_at = NULL, updated_at = now() WHERE job_id = $1",
                {Int(job.job_id)})
            .status());
    if (options.follow_up.has_value()) SEMEDGE_RETURN_IF_ERROR(Enqueue(tx, *options.follow_up, job.tile).status());
    return NotifyIfWaiting(tx, job.kind, job.tile);
  }();
  if (!status.ok()) {
    (void)tx.ExecScript("ROLLBACK");
    return status;
  }
  return tx.ExecScript("COMMIT");
}

absl::StatusOr<FailOutcome> JobQueue::Fail(const Job& job, std::string_view error) {
  return WithRetries([&] { return EndAttempt(job, error.empty() ? std::string_view("unknown error") : error); });
}

absl::Status JobQueue::Release(const Job& job) {
  return WithRetries([&] { return EndAttempt(job, std::nullopt); }).status();
}

absl::StatusOr<FailOutcome> JobQueue::EndAttempt(const Job& job, std::optional<std::string_view> error) {
  SEMEDGE_ASSIGN_OR_RETURN(db::ConnectionPool::Lease conn, pool_->Acquire());
  FailOutcome outcome = FailOutcome::kRetry;
  absl::Status status = db::InTransaction(*conn, [&]() -> absl::Status {
    SEMEDGE_ASSIGN_OR_RETURN(
        db::Result fenced,
        conn->Exec(absl::StrCat("SELECT attempts >= max_attempts, EXISTS (SELECT 1 FROM jobs p WHERE p.kind = j.kind"
                                " AND p.z = j.z AND p.x = j.x AND p.y = j.y AND p.state = 'pending') "
                                "FROM jobs j WHERE ",
                                kFence, " FOR UPDATE OF j"),
                   FenceParams(job)));
    if (fenced.rows() != 1) return LeaseLostError(job);
    const bool exhausted = fenced.Get(0, 0) == "t";
    const bool tile_has_pending = fenced.Get(0, 1) == "t";
    // Released, the attempt does not count and the job is claimable at once.
    const std::chrono::milliseconds backoff =
        error.has_value() ? RetryBackoff(job.attempt) : std::chrono::milliseconds(0);
    const std::string attempts = error.has_value() ? "attempts" : "attempts - 1";
    const std::string retry_at = absl::StrCat("now() + interval '", backoff.count(), " milliseconds'");
    std::vector<db::Param> params = {Int(job.job_id), error.has_value() ? Text(*error) : db::Param::Null()};
    std::string sql;
    if (error.has_value() && exhausted) {
      outcome = FailOutcome::kParked;
      sql = "UPDATE jobs SET state = 'failed', lease_expires_at = NULL, not_before = NULL";
    } else if (tile_has_pending) {
      // The pending job cannot take the tile's place in the queue (one pending per tile): this
      // one stays running without an owner, its lease ending with the backoff, and holds the
      // tile until it is retried. The pending job still waits behind it.
      sql = absl::StrCat("UPDATE jobs SET lease_owner = NULL, attempts = ", attempts,
                         ", lease_expires_at = ", retry_at);
    } else {
      sql = absl::StrCat("UPDATE jobs SET state = 'pending', lease_owner = NULL, lease_expires_at = NULL,"
                         " attempts = ",
                         attempts, ", not_before = ", retry_at);
    }
    absl::StrAppend(&sql, ", last_error = coalesce($2, last_error), updated_at = now() WHERE job_id = $1");
    SEMEDGE_RETURN_IF_ERROR(conn->Exec(sql, params).status());
    // Either this job or the tile's pending one is claimable now (or after the backoff).
    return Notify(*conn, job.kind);
  });
  if (!status.ok()) return status;
  return outcome;
}

absl::StatusOr<bool> JobQueue::Enqueue(db::Connection& conn, JobKind kind, const geo::TileKey& tile) {
  SEMEDGE_ASSIGN_OR_RETURN(db::Result inserted,
                           conn.Exec("INSERT INTO jobs (kind, z, x, y) VALUES ($1, $2, $3, $4) "
                                     "ON CONFLICT (kind, z, x, y) WHERE state = 'pending' DO NOTHING RETURNING job_id",
                                     KindAndTile(kind, tile)));
  SEMEDGE_RETURN_IF_ERROR(Notify(conn, kind));
  return inserted.rows() == 1;
}

absl::StatusOr<bool> JobQueue::Enqueue(JobKind kind, const geo::TileKey& tile) {
  return WithRetries([&]() -> absl::StatusOr<bool> {
    SEMEDGE_ASSIGN_OR_RETURN(db::ConnectionPool::Lease conn, pool_->Acquire());
    return Enqueue(*conn, kind, tile);
  });
}

}  // namespace semedge::jobs
