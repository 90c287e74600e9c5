#include "common/jobs/worker.h"

#include <algorithm>
#include <exception>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "common/util/logging.h"
#include "common/util/status_macros.h"

namespace semedge::jobs {
namespace {

using Clock = std::chrono::steady_clock;

double SecondsSince(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

}  // namespace

std::string WorkerSummary::BriefReport() const {
  return absl::StrCat("claimed=", claimed, " completed=", completed, " failed=", failed, " parked=", parked,
                      " abandoned=", abandoned, " lease_lost=", lease_lost, " notify_wakeups=", notify_wakeups,
                      " poll_wakeups=", poll_wakeups, " claim_errors=", claim_errors);
}

absl::Status Worker::Options::Validate() const {
  if (worker_id.empty()) return absl::InvalidArgumentError("worker_id: must not be empty");
  if (lease.count() <= 0) return absl::InvalidArgumentError("lease: must be positive");
  if (heartbeat_interval.count() < 0 || heartbeat_interval >= lease) {
    return absl::InvalidArgumentError("heartbeat_interval: must be in [0, lease)");
  }
  if (poll_interval.count() <= 0) return absl::InvalidArgumentError("poll_interval: must be positive");
  if (stop_latency.count() <= 0) return absl::InvalidArgumentError("stop_latency: must be positive");
  return absl::OkStatus();
}

std::chrono::milliseconds Worker::Options::EffectiveHeartbeatInterval() const {
  if (heartbeat_interval.count() > 0) return heartbeat_interval;
  return std::max(lease / 3, std::chrono::milliseconds(1));
}

Worker::Worker(Options options, JobQueue* queue, JobHandler handler, std::shared_ptr<spdlog::logger> logger)
    : options_(std::move(options)),
      queue_(queue),
      handler_(std::move(handler)),
      logger_(logger != nullptr ? std::move(logger) : util::NullLogger()) {}

Worker::~Worker() { Stop(StopMode::kAbandon); }

WorkerSummary Worker::summary() const {
  WorkerSummary summary;
  summary.claimed = counters_.claimed.load();
  summary.completed = counters_.completed.load();
  summary.failed = counters_.failed.load();
  summary.parked = counters_.parked.load();
  summary.abandoned = counters_.abandoned.load();
  summary.lease_lost = counters_.lease_lost.load();
  summary.notify_wakeups = counters_.notify_wakeups.load();
  summary.poll_wakeups = counters_.poll_wakeups.load();
  summary.claim_errors = counters_.claim_errors.load();
  return summary;
}

absl::Status Worker::Start() {
  SEMEDGE_RETURN_IF_ERROR(options_.Validate());
  if (thread_.joinable()) return absl::FailedPreconditionError("worker: started already");
  thread_ = std::thread([this] {
    absl::StatusOr<WorkerSummary> summary = Run();
    if (!summary.ok()) {
      logger_->error("worker_failed worker_id={} error=\"{}\"", options_.worker_id, summary.status().ToString());
    }
  });
  return absl::OkStatus();
}

void Worker::RequestStop(StopMode mode) {
  {
    std::lock_guard<std::mutex> lock(stop_mutex_);
    if (mode == StopMode::kAbandon) abandon_ = true;
    stop_ = true;
  }
  stop_cv_.notify_all();
}

WorkerSummary Worker::Stop(StopMode mode) {
  RequestStop(mode);
  if (thread_.joinable()) thread_.join();
  return summary();
}

void Worker::SleepUnlessStopped(std::chrono::milliseconds duration) {
  std::unique_lock<std::mutex> lock(stop_mutex_);
  stop_cv_.wait_for(lock, duration, [this] { return stop_.load(); });
}

absl::StatusOr<WorkerSummary> Worker::Run() {
  SEMEDGE_RETURN_IF_ERROR(options_.Validate());
  const std::string_view kind = JobKindName(options_.kind);
  logger_->info("worker_started worker_id={} kind={} lease_ms={} heartbeat_ms={} poll_ms={}", options_.worker_id, kind,
                options_.lease.count(), options_.EffectiveHeartbeatInterval().count(), options_.poll_interval.count());
  std::optional<db::Connection> listener;
  while (!stop_) {
    // Listen before claiming, so that a job enqueued after the claim's look is announced.
    if (!listener.has_value() || !listener->IsHealthy()) {
      listener.reset();
      absl::StatusOr<db::Connection> conn = db::Connection::Open(queue_->pool()->conninfo());
      absl::Status listening = conn.ok() ? conn->ExecScript(absl::StrCat("LISTEN ", kJobsChannel)) : conn.status();
      if (listening.ok()) {
        listener.emplace(std::move(*conn));
      } else {
        logger_->warn("listen_failed worker_id={} error=\"{}\" fallback=poll", options_.worker_id,
                      listening.ToString());
      }
    }

    absl::StatusOr<ClaimResult> claim = queue_->Claim(options_.kind, options_.worker_id, options_.lease);
    if (!claim.ok()) {
      ++counters_.claim_errors;
      logger_->warn("claim_failed worker_id={} kind={} error=\"{}\"", options_.worker_id, kind,
                    claim.status().ToString());
      SleepUnlessStopped(options_.poll_interval);
      continue;
    }
    for (const std::string& error : claim->retried_errors) {
      logger_->warn("claim_retried worker_id={} kind={} error=\"{}\"", options_.worker_id, kind, error);
    }
    for (const ParkedJob& parked : claim->parked) {
      ++counters_.parked;
      logger_->error("job_parked job_id={} kind={} tile={} attempts={} error=\"{}\"", parked.job_id, kind,
                     parked.tile.ToString(), parked.attempts, parked.error);
    }
    if (claim->job.has_value()) {
      Process(*claim->job);
      continue;
    }
    if (!claim->parked.empty()) continue;  // more may be waiting behind the parked ones

    switch (WaitForWork(listener)) {
      case Wakeup::kNotify:
        ++counters_.notify_wakeups;
        break;
      case Wakeup::kPoll:
        ++counters_.poll_wakeups;
        break;
      case Wakeup::kStop:
        break;
    }
  }
  const WorkerSummary result = summary();
  logger_->info("worker_stopped worker_id={} kind={} {}", options_.worker_id, kind, result.BriefReport());
  return result;
}

Worker::Wakeup Worker::WaitForWork(std::optional<db::Connection>& listener) {
  const Clock::time_point deadline = Clock::now() + options_.poll_interval;
  const std::string_view kind = JobKindName(options_.kind);
  while (!stop_) {
    const auto remaining = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Clock::now());
    if (remaining.count() <= 0) return Wakeup::kPoll;
    if (!listener.has_value()) {
      SleepUnlessStopped(remaining);
      continue;
    }
    // In slices, to see a stop request: the wait ends early on data on the socket anyway.
    absl::StatusOr<std::vector<std::pair<std::string, std::string>>> notifications =
        listener->WaitForNotifications(std::min(remaining, options_.stop_latency));
    if (!notifications.ok()) {
      logger_->warn("listen_lost worker_id={} error=\"{}\"", options_.worker_id, notifications.status().ToString());
      listener.reset();
      continue;
    }
    for (const auto& [channel, payload] : *notifications) {
      if (channel == kJobsChannel && (payload.empty() || payload == kind)) return Wakeup::kNotify;
    }
  }
  return Wakeup::kStop;
}

absl::StatusOr<JobResult> Worker::RunHandler(const Job& job, const JobControl& control) {
  try {
    return handler_(job, control);
  } catch (const std::exception& e) {
    return absl::InternalError(absl::StrCat("handler threw: ", e.what()));
  }
}

void Worker::Process(const Job& job) {
  ++counters_.claimed;
  const Clock::time_point started = Clock::now();
  const std::string tile = job.tile.ToString();
  const std::string_view kind = JobKindName(job.kind);
  logger_->info("job_claimed job_id={} kind={} tile={} attempt={}/{} worker_id={} previous_error=\"{}\"", job.job_id,
                kind, tile, job.attempt, job.max_attempts, job.worker_id, job.previous_error);

  JobControl control(&abandon_);
  std::mutex mutex;
  std::condition_variable handler_done_cv;
  bool handler_done = false;
  std::thread heartbeat([&] {
    std::unique_lock<std::mutex> lock(mutex);
    while (!handler_done_cv.wait_for(lock, options_.EffectiveHeartbeatInterval(), [&] { return handler_done; })) {
      lock.unlock();
      const absl::Status renewed = queue_->Heartbeat(job, options_.lease);
      lock.lock();
      if (IsLeaseLost(renewed)) {
        control.lease_lost_ = true;
        logger_->warn("lease_lost job_id={} kind={} tile={} attempt={} worker_id={}", job.job_id, kind, tile,
                      job.attempt, job.worker_id);
        return;
      }
      // A passing database error: the lease may still hold until the next try.
      if (!renewed.ok()) {
        logger_->warn("heartbeat_failed job_id={} worker_id={} error=\"{}\"", job.job_id, job.worker_id,
                      renewed.ToString());
      }
    }
  });
  absl::StatusOr<JobResult> result = RunHandler(job, control);
  {
    std::lock_guard<std::mutex> lock(mutex);
    handler_done = true;
  }
  handler_done_cv.notify_all();
  heartbeat.join();

  if (result.ok()) {
    // Fenced by the lease: refused if the heartbeat lost it or another worker took the job.
    const absl::Status completed =
        queue_->Complete(job, result->write_results, JobQueue::CompleteOptions{result->follow_up});
    if (completed.ok()) {
      ++counters_.completed;
      logger_->info("job_done job_id={} kind={} tile={} attempt={} seconds={:.3f} follow_up={}", job.job_id, kind, tile,
                    job.attempt, SecondsSince(started),
                    result->follow_up.has_value() ? JobKindName(*result->follow_up) : "none");
    } else if (IsLeaseLost(completed)) {
      Drop(job, absl::OkStatus());
    } else {
      Fail(job, completed);
    }
    return;
  }
  if (control.LeaseLost()) {
    // The job is another worker's now; there is nothing to record.
    Drop(job, result.status());
    return;
  }
  if (abandon_) {
    const absl::Status released = queue_->Release(job);
    if (released.ok()) {
      ++counters_.abandoned;
      logger_->info("job_abandoned job_id={} kind={} tile={} attempt={}", job.job_id, kind, tile, job.attempt);
    } else if (IsLeaseLost(released)) {
      Drop(job, absl::OkStatus());
    } else {
      // The lease runs out by itself; another worker takes the job then.
      logger_->warn("job_release_failed job_id={} error=\"{}\"", job.job_id, released.ToString());
    }
    return;
  }
  Fail(job, result.status());
}

void Worker::Drop(const Job& job, const absl::Status& error) {
  ++counters_.lease_lost;
  if (error.ok()) {
    logger_->warn("job_dropped job_id={} kind={} tile={} attempt={} reason=lease_lost", job.job_id,
                  JobKindName(job.kind), job.tile.ToString(), job.attempt);
  } else {
    logger_->warn("job_dropped job_id={} kind={} tile={} attempt={} reason=lease_lost error=\"{}\"", job.job_id,
                  JobKindName(job.kind), job.tile.ToString(), job.attempt, error.ToString());
  }
}

void Worker::Fail(const Job& job, const absl::Status& error) {
  const std::string_view kind = JobKindName(job.kind);
  const std::string tile = job.tile.ToString();
  const absl::StatusOr<FailOutcome> outcome = queue_->Fail(job, error.ToString());
  if (!outcome.ok()) {
    if (IsLeaseLost(outcome.status())) {
      // Another worker took the job while this one could not reach the database.
      Drop(job, error);
    } else {
      // The lease runs out by itself; the job is retried then.
      logger_->warn("job_fail_unrecorded job_id={} error=\"{}\" db_error=\"{}\"", job.job_id, error.ToString(),
                    outcome.status().ToString());
    }
    return;
  }
  if (*outcome == FailOutcome::kParked) {
    ++counters_.parked;
    logger_->error("job_parked job_id={} kind={} tile={} attempts={} error=\"{}\"", job.job_id, kind, tile, job.attempt,
                   error.ToString());
  } else {
    ++counters_.failed;
    logger_->warn("job_failed job_id={} kind={} tile={} attempt={}/{} error=\"{}\"", job.job_id, kind, tile,
                  job.attempt, job.max_attempts, error.ToString());
  }
}

}  // namespace semedge::jobs
