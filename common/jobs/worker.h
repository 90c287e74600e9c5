#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/db/connection.h"
#include "common/jobs/job_queue.h"
#include "spdlog/logger.h"

namespace semedge::jobs {

// What a handler hands back when its work succeeded: the writes that publish it, which the
// worker runs in the transaction that marks the job done (and only if the lease still holds).
struct JobResult {
  // May be empty: nothing to write.
  JobQueue::WriteResults write_results;
  // A job to enqueue for the same tile in that transaction, e.g. reconstruct after merge.
  std::optional<JobKind> follow_up;
};

// Lets a long handler notice that its work is no longer wanted, to return early.
class JobControl {
 public:
  // The lease was lost (another worker has the job now) or the worker is stopping with
  // kAbandon: nothing of this run will be published.
  bool Cancelled() const { return lease_lost_.load() || abandon_->load(); }
  bool LeaseLost() const { return lease_lost_.load(); }

 private:
  friend class Worker;
  explicit JobControl(const std::atomic<bool>* abandon) : abandon_(abandon) {}
  std::atomic<bool> lease_lost_{false};
  const std::atomic<bool>* abandon_;
};

// Does one job's work. Reads what it needs itself; returns the writes that publish the result
// (see JobResult), or an error that ends the attempt (retried, or parked when attempts ran out).
using JobHandler = std::function<absl::StatusOr<JobResult>(const Job& job, const JobControl& control)>;

struct WorkerSummary {
  int64_t claimed = 0;
  int64_t completed = 0;
  // Attempts that ended in an error and will be retried.
  int64_t failed = 0;
  // Jobs set aside after their last attempt, by this worker's Fail or found by its claims.
  int64_t parked = 0;
  // Given back unfinished at a stop with kAbandon.
  int64_t abandoned = 0;
  // Attempts whose lease another worker had taken by the time they ended; nothing published.
  int64_t lease_lost = 0;
  // Claims that followed a notification, and those that followed a poll timeout.
  int64_t notify_wakeups = 0;
  int64_t poll_wakeups = 0;
  // Database errors met by claims (the worker waits a poll interval and tries again).
  int64_t claim_errors = 0;

  // "claimed=3 completed=2 failed=1 ..." for a log line.
  std::string BriefReport() const;
};

// The loop of one worker process (or thread) of a kind: waits on LISTEN semedge_jobs with a
// poll as the fallback, claims jobs, runs the handler while a heartbeat thread renews the lease
// every lease/3, then completes (publishing the handler's writes atomically), fails or gives
// back the job. Jobs run one at a time; run several Workers for more.
//
//   JobQueue queue(JobQueue::Options(), &pool);
//   Worker::Options options;
//   options.kind = JobKind::kMerge;
//   options.worker_id = absl::StrCat(hostname, ":", getpid());
//   Worker worker(options, &queue, [&](const Job& job, const JobControl& control)
//                     -> absl::StatusOr<JobResult> {
//     SEMEDGE_ASSIGN_OR_RETURN(Poses poses, MergeTile(job.tile, control));
//     return JobResult{[poses](db::Connection& conn) { return WritePoses(conn, poses); },
//                      JobKind::kReconstruct};
//   }, logger);
//   SEMEDGE_RETURN_IF_ERROR(worker.Start());
//   ... on SIGTERM:
//   worker.Stop(Worker::StopMode::kFinish);
class Worker {
 public:
  struct Options {
    JobKind kind = JobKind::kMerge;
    // Unique among the workers, e.g. host:pid; the lease owner in the jobs table.
    std::string worker_id;
    // Lease of a claimed job, ms: how long a dead worker's job waits before another takes it.
    std::chrono::milliseconds lease{30000};
    // Lease renewal period, ms; 0: lease / 3.
    std::chrono::milliseconds heartbeat_interval{0};
    // Claim attempt without a notification (the fallback for lost ones), ms.
    std::chrono::milliseconds poll_interval{2000};
    // Longest delay before a stop request is seen while idle, ms.
    std::chrono::milliseconds stop_latency{100};

    absl::Status Validate() const;
    std::chrono::milliseconds EffectiveHeartbeatInterval() const;
  };

  enum class StopMode {
    kFinish,   // finish (complete or fail) the current job, then stop
    kAbandon,  // tell the handler to give up (JobControl::Cancelled) and give the job back
  };

  // `queue` outlives the worker; it also provides the conninfo for the LISTEN connection.
  Worker(Options options,
         JobQueue* queue,
         JobHandler handler,
         std::shared_ptr<spdlog::logger> logger);
  // Stops with kAbandon if still running.
  ~Worker();
  Worker(const Worker&) = delete;
  Worker& operator=(const Worker&) = delete;

  // Runs the loop in the calling thread until a stop is requested.
  absl::StatusOr<WorkerSummary> Run();

  // Runs the loop on a thread of its own.
  absl::Status Start();
  // Asks the loop to stop; returns at once. Thread-safe (not async-signal-safe: call it from a
  // signal-watching thread, not from a signal handler).
  void RequestStop(StopMode mode);
  // RequestStop, then waits for the thread of Start to end.
  WorkerSummary Stop(StopMode mode);

  // Counts so far.
  WorkerSummary summary() const;

 private:
  struct Counters {
    std::atomic<int64_t> claimed{0}, completed{0}, failed{0}, parked{0}, abandoned{0}, lease_lost{0},
        notify_wakeups{0}, poll_wakeups{0}, claim_errors{0};
  };
  enum class Wakeup { kNotify, kPoll, kStop };

  // Waits up to poll_interval for a notification of this kind, or a stop.
  Wakeup WaitForWork(std::optional<db::Connection>& listener);
  // Sleeps up to `duration` unless a stop is requested first.
  void SleepUnlessStopped(std::chrono::milliseconds duration);
  // Claimed: runs the handler with heartbeats, then completes, fails or gives back the job.
  void Process(const Job& job);
  absl::StatusOr<JobResult> RunHandler(const Job& job, const JobControl& control);
  void Fail(const Job& job, const absl::Status& error);
  // Counts and logs a job this worker gives up because another took it over (`error`: what
  // the attempt ended with, if anything).
  void Drop(const Job& job, const absl::Status& error);

  const Options options_;
  JobQueue* const queue_;
  const JobHandler handler_;
  const std::shared_ptr<spdlog::logger> logger_;

  std::atomic<bool> stop_{false};
  std::atomic<bool> abandon_{false};
  std::mutex stop_mutex_;
  std::condition_variable stop_cv_;
  std::thread thread_;
  Counters counters_;
};

}  // namespace semedge::jobs
