#include "common/jobs/worker.h"

#include <atomic>
#include <condition_variable>
#include <mutex>
#include <thread>

#include <gtest/gtest.h>
#include <spdlog/sinks/ringbuffer_sink.h>
#include <spdlog/spdlog.h>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "common/jobs/job_test_helpers.h"
#include "common/util/logging.h"

namespace semedge::jobs {
namespace {

using namespace std::chrono_literals;
using Clock = std::chrono::steady_clock;
using testing::JobsTest;
using testing::TestTile;

using WorkerTest = JobsTest;

Worker::Options FastOptions(const std::string& id, JobKind kind = JobKind::kMerge) {
  Worker::Options options;
  options.kind = kind;
  options.worker_id = id;
  options.lease = 400ms;
  options.poll_interval = 5s;  // longer than any test waits: only notifications wake it
  options.stop_latency = 20ms;
  return options;
}

// Records the jobs a handler ran and lets a test wait for them.
class Recorder {
 public:
  void Add(const Job& job) {
    std::lock_guard<std::mutex> lock(mutex_);
    jobs_.push_back(job);
    at_.push_back(Clock::now());
    cv_.notify_all();
  }
  bool WaitFor(size_t count, std::chrono::milliseconds timeout) {
    std::unique_lock<std::mutex> lock(mutex_);
    return cv_.wait_for(lock, timeout, [&] { return jobs_.size() >= count; });
  }
  Job job(size_t i) {
    std::lock_guard<std::mutex> lock(mutex_);
    return jobs_.at(i);
  }
  Clock::time_point at(size_t i) {
    std::lock_guard<std::mutex> lock(mutex_);
    return at_.at(i);
  }

 private:
  std::mutex mutex_;
  std::condition_variable cv_;
  std::vector<Job> jobs_;
  std::vector<Clock::time_point> at_;
};

// Waits until `predicate` holds, up to `timeout`.
template <typename Predicate>
bool Eventually(Predicate predicate, std::chrono::milliseconds timeout = 3s) {
  const Clock::time_point deadline = Clock::now() + timeout;
  while (Clock::now() < deadline) {
    if (predicate()) return true;
    std::this_thread::sleep_for(10ms);
  }
  return predicate();
}

TEST(WorkerOptions, AreValidated) {
  Worker::Options options;
  EXPECT_FALSE(options.Validate().ok()) << "no worker_id";
  options.worker_id = "w1";
  EXPECT_TRUE(options.Validate().ok());
  EXPECT_EQ(options.EffectiveHeartbeatInterval(), 10s);
  options.heartbeat_interval = options.lease;
  EXPECT_FALSE(options.Validate().ok());
  options.heartbeat_interval = 0ms;
  options.poll_interval = 0ms;
  EXPECT_FALSE(options.Validate().ok());
}

TEST_F(WorkerTest, WakesOnANotificationWellUnderThePollInterval) {
  JobQueue queue(NoBackoff(), &pool_);
  Recorder recorder;
  Worker worker(FastOptions("m1"), &queue, [&](const Job& job, const JobControl&) -> absl::StatusOr<JobResult> {
    recorder.Add(job);
    return JobResult{};
  }, nullptr);
  ASSERT_TRUE(worker.Start().ok());
  std::this_thread::sleep_for(300ms);  // idle, listening
  AddTile(TestTile(0));
  const Clock::time_point enqueued = Clock::now();
  ASSERT_TRUE(queue.Enqueue(JobKind::kMerge, TestTile(0)).ok());
  ASSERT_TRUE(recorder.WaitFor(1, 3s));
  EXPECT_LT(recorder.at(0) - enqueued, 500ms);
  EXPECT_TRUE(Eventually([&] { return worker.summary().completed == 1; }));
  // A notification for another kind does not wake it for nothing.
  ASSERT_TRUE(conn_->ExecScript(absl::StrCat("NOTIFY ", kJobsChannel, ", 'reconstruct'")).ok());
  std::this_thread::sleep_for(100ms);
  const WorkerSummary summary = worker.Stop(Worker::StopMode::kFinish);
  EXPECT_EQ(summary.notify_wakeups, 1);
  EXPECT_EQ(summary.poll_wakeups, 0);
  EXPECT_EQ(summary.claimed, 1);
  EXPECT_EQ(JobState(recorder.job(0).job_id), "done");
}

TEST_F(WorkerTest, FindsAJobByPollingWhenNoNotificationCame) {
  JobQueue queue(NoBackoff(), &pool_);
  Recorder recorder;
  Worker::Options options = FastOptions("m1");
  options.poll_interval = 300ms;
  Worker worker(options, &queue, [&](const Job& job, const JobControl&) -> absl::StatusOr<JobResult> {
    recorder.Add(job);
    return JobResult{};
  }, nullptr);
  ASSERT_TRUE(worker.Start().ok());
  std::this_thread::sleep_for(100ms);
  const int64_t job_id = InsertJob(JobKind::kMerge, TestTile(0));  // no NOTIFY
  ASSERT_TRUE(recorder.WaitFor(1, 2s));
  EXPECT_EQ(recorder.job(0).job_id, job_id);
  const WorkerSummary summary = worker.Stop(Worker::StopMode::kFinish);
  EXPECT_GE(summary.poll_wakeups, 1);
  EXPECT_EQ(summary.notify_wakeups, 0);
}

TEST_F(WorkerTest, HeartbeatsKeepALongJobFromOtherWorkers) {
  JobQueue queue(NoBackoff(), &pool_);
  const int64_t job_id = InsertJob(JobKind::kMerge, TestTile(0));
  std::atomic<bool> running{false};
  Worker worker(FastOptions("m1"), &queue, [&](const Job&, const JobControl& control) -> absl::StatusOr<JobResult> {
    running = true;
    std::this_thread::sleep_for(1200ms);  // three leases
    EXPECT_FALSE(control.Cancelled());
    return JobResult{};
  }, nullptr);
  ASSERT_TRUE(worker.Start().ok());
  ASSERT_TRUE(Eventually([&] { return running.load(); }));
  int stolen = 0;
  while (running && JobState(job_id) == "running") {
    absl::StatusOr<ClaimResult> claim = queue.Claim(JobKind::kMerge, "thief", 30s);
    ASSERT_TRUE(claim.ok());
    if (claim->job.has_value()) ++stolen;
    std::this_thread::sleep_for(50ms);
  }
  EXPECT_TRUE(Eventually([&] { return JobState(job_id) == "done"; }));
  EXPECT_EQ(stolen, 0);
  EXPECT_EQ(Column(job_id, "attempts"), "1");
  worker.Stop(Worker::StopMode::kFinish);
}

TEST_F(WorkerTest, PublishesTheResultAndTheFollowUpWhichTheNextWorkerPicksUp) {
  JobQueue queue(NoBackoff(), &pool_);
  const geo::TileKey tile = TestTile(0);
  Worker merge(FastOptions("m1"), &queue, [&](const Job& job, const JobControl&) -> absl::StatusOr<JobResult> {
    return JobResult{[tile = job.tile](db::Connection& conn) { return SetVersion(conn, tile, 1); },
                     JobKind::kReconstruct};
  }, util::NullLogger());
  Recorder reconstructed;
  Worker reconstruct(FastOptions("r1", JobKind::kReconstruct), &queue,
                     [&](const Job& job, const JobControl&) -> absl::StatusOr<JobResult> {
                       reconstructed.Add(job);
                       return JobResult{};
                     }, nullptr);
  ASSERT_TRUE(merge.Start().ok());
  ASSERT_TRUE(reconstruct.Start().ok());
  std::this_thread::sleep_for(200ms);
  AddTile(tile);
  ASSERT_TRUE(queue.Enqueue(JobKind::kMerge, tile).ok());
  ASSERT_TRUE(reconstructed.WaitFor(1, 2s)) << "woken by the follow-up's notification";
  EXPECT_EQ(reconstructed.job(0).tile, tile);
  EXPECT_EQ(TileVersion(tile), 1);
  merge.Stop(Worker::StopMode::kFinish);
  reconstruct.Stop(Worker::StopMode::kFinish);
}

TEST_F(WorkerTest, RetriesAFailingHandlerThenParksTheJob) {
  JobQueue queue(NoBackoff(), &pool_);
  const int64_t job_id = InsertJob(JobKind::kMerge, TestTile(0), /*max_attempts=*/2);
  std::atomic<int> calls{0};
  Worker worker(FastOptions("m1"), &queue, [&](const Job&, const JobControl&) -> absl::StatusOr<JobResult> {
    ++calls;
    return absl::InternalError("solver diverged");
  }, nullptr);
  ASSERT_TRUE(worker.Start().ok());
  ASSERT_TRUE(Eventually([&] { return JobState(job_id) == "failed"; }));
  const WorkerSummary summary = worker.Stop(Worker::StopMode::kFinish);
  EXPECT_EQ(calls.load(), 2);
  EXPECT_EQ(summary.failed, 1);
  EXPECT_EQ(summary.parked, 1);
  EXPECT_TRUE(absl::StrContains(Column(job_id, "last_error"), "solver diverged"));
}

TEST_F(WorkerTest, AHandlerThatLostItsLeaseIsCancelledAndPublishesNothing) {
  JobQueue queue(NoBackoff(), &pool_);
  const geo::TileKey tile = TestTile(0);
  const int64_t job_id = InsertJob(JobKind::kMerge, tile);
  std::atomic<bool> running{false}, cancelled{false};
  Worker worker(FastOptions("m1"), &queue, [&](const Job&, const JobControl& control) -> absl::StatusOr<JobResult> {
    running = true;
    if (Eventually([&] { return control.Cancelled(); }, 3s)) cancelled = true;
    return JobResult{[tile](db::Connection& conn) { return SetVersion(conn, tile, 9); }, std::nullopt};
  }, nullptr);
  ASSERT_TRUE(worker.Start().ok());
  ASSERT_TRUE(Eventually([&] { return running.load(); }));
  // As if the worker had been cut off for longer than its lease and another had taken over.
  Sql("UPDATE jobs SET lease_owner = 'other', attempts = attempts + 1,"
      " lease_expires_at = now() + interval '1 hour' WHERE job_id = $1",
      {Int(job_id)});
  ASSERT_TRUE(Eventually([&] { return worker.summary().lease_lost == 1; }));
  EXPECT_TRUE(cancelled.load());
  EXPECT_EQ(TileVersion(tile), 0);
  EXPECT_EQ(Column(job_id, "lease_owner"), "other");
  EXPECT_EQ(worker.Stop(Worker::StopMode::kFinish).completed, 0);
}

TEST_F(WorkerTest, AFailureAfterATakeOverIsDroppedAndLogged) {
  JobQueue queue(NoBackoff(), &pool_);
  const int64_t job_id = InsertJob(JobKind::kMerge, TestTile(0));
  auto sink = std::make_shared<spdlog::sinks::ringbuffer_sink_mt>(64);
  auto logger = std::make_shared<spdlog::logger>("worker_test", sink);
  std::atomic<bool> ran{false};
  Worker worker(FastOptions("m1"), &queue, [&](const Job&, const JobControl&) -> absl::StatusOr<JobResult> {
    // As if the database had been out of reach until another worker took the job over.
    Sql("UPDATE jobs SET lease_owner = 'other', attempts = attempts + 1,"
        " lease_expires_at = now() + interval '1 hour' WHERE job_id = $1",
        {Int(job_id)});
    ran = true;
    return absl::UnavailableError("database: connection lost");
  }, logger);
  ASSERT_TRUE(worker.Start().ok());
  ASSERT_TRUE(Eventually([&] { return worker.summary().lease_lost == 1; }));
  const WorkerSummary summary = worker.Stop(Worker::StopMode::kFinish);
  EXPECT_TRUE(ran.load());
  EXPECT_EQ(summary.failed, 0);
  EXPECT_EQ(Column(job_id, "lease_owner"), "other");
  EXPECT_EQ(Column(job_id, "state"), "running");
  bool logged = false;
  for (const std::string& line : sink->last_formatted()) {
    logged = logged || absl::StrContains(line, absl::StrCat("job_dropped job_id=", job_id));
  }
  EXPECT_TRUE(logged) << "the worker's log says nothing about the dropped job";
}

TEST_F(WorkerTest, LogsAClaimItTriedAgain) {
  JobQueue queue(NoBackoff(), &pool_);
  const int64_t job_id = InsertJob(JobKind::kMerge, TestTile(0));
  FailTheNextJobUpdate();
  auto sink = std::make_shared<spdlog::sinks::ringbuffer_sink_mt>(64);
  auto logger = std::make_shared<spdlog::logger>("worker_test", sink);
  Worker worker(FastOptions("m1"), &queue, [&](const Job&, const JobControl&) -> absl::StatusOr<JobResult> {
    return JobResult{};
  }, logger);
  ASSERT_TRUE(worker.Start().ok());
  ASSERT_TRUE(Eventually([&] { return worker.summary().completed == 1; }));
  worker.Stop(Worker::StopMode::kFinish);
  EXPECT_EQ(JobState(job_id), "done");
  bool logged = false;
  for (const std::string& line : sink->last_formatted()) {
    logged = logged || (absl::StrContains(line, "claim_retried worker_id=m1 kind=merge") &&
                        absl::StrContains(line, "injected failure"));
  }
  EXPECT_TRUE(logged) << "the worker's log says nothing about the claim it tried again";
}

TEST_F(WorkerTest, StopFinishesTheCurrentJob) {
  JobQueue queue(NoBackoff(), &pool_);
  const int64_t job_id = InsertJob(JobKind::kMerge, TestTile(0));
  InsertJob(JobKind::kMerge, TestTile(1));
  std::atomic<bool> running{false};
  Worker worker(FastOptions("m1"), &queue, [&](const Job&, const JobControl& control) -> absl::StatusOr<JobResult> {
    running = true;
    std::this_thread::sleep_for(300ms);
    EXPECT_FALSE(control.Cancelled());
    return JobResult{};
  }, nullptr);
  ASSERT_TRUE(worker.Start().ok());
  ASSERT_TRUE(Eventually([&] { return running.load(); }));
  const WorkerSummary summary = worker.Stop(Worker::StopMode::kFinish);
  EXPECT_EQ(summary.completed, 1);
  EXPECT_EQ(summary.claimed, 1) << "no new job after the stop request";
  EXPECT_EQ(JobState(job_id), "done");
  EXPECT_EQ(Count("SELECT count(*) FROM jobs WHERE state = 'pending'"), 1);
}

TEST_F(WorkerTest, StopAbandonsTheCurrentJobCleanly) {
  JobQueue queue(NoBackoff(), &pool_);
  const int64_t job_id = InsertJob(JobKind::kMerge, TestTile(0));
  std::atomic<bool> running{false};
  Worker worker(FastOptions("m1"), &queue, [&](const Job&, const JobControl& control) -> absl::StatusOr<JobResult> {
    running = true;
    while (!control.Cancelled()) std::this_thread::sleep_for(5ms);
    return absl::CancelledError("stopping");
  }, nullptr);
  ASSERT_TRUE(worker.Start().ok());
  ASSERT_TRUE(Eventually([&] { return running.load(); }));
  const Clock::time_point asked = Clock::now();
  const WorkerSummary summary = worker.Stop(Worker::StopMode::kAbandon);
  EXPECT_LT(Clock::now() - asked, 1s);
  EXPECT_EQ(summary.abandoned, 1);
  EXPECT_EQ(summary.failed, 0);
  EXPECT_EQ(JobState(job_id), "pending");
  EXPECT_EQ(Column(job_id, "attempts"), "0");
  EXPECT_EQ(Column(job_id, "lease_owner"), "");
}

TEST_F(WorkerTest, StopsPromptlyWhenIdle) {
  JobQueue queue(NoBackoff(), &pool_);
  Worker worker(FastOptions("m1"), &queue, [](const Job&, const JobControl&) -> absl::StatusOr<JobResult> {
    return JobResult{};
  }, nullptr);
  ASSERT_TRUE(worker.Start().ok());
  EXPECT_EQ(worker.Start().code(), absl::StatusCode::kFailedPrecondition);
  std::this_thread::sleep_for(100ms);
  const Clock::time_point asked = Clock::now();
  worker.Stop(Worker::StopMode::kFinish);
  EXPECT_LT(Clock::now() - asked, 500ms);
}

}  // namespace
}  // namespace semedge::jobs
