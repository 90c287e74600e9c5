#include "common/jobs/job_queue.h"

#include <algorithm>
#include <atomic>
#include <map>
#include <mutex>
#include <random>
#include <set>
#include <stdexcept>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "common/jobs/job_test_helpers.h"

namespace semedge::jobs {
namespace {

using namespace std::chrono_literals;
using testing::JobsTest;
using testing::TestTile;

using JobQueueTest = JobsTest;

Job MustClaim(JobQueue& queue, JobKind kind, const std::string& worker, std::chrono::milliseconds lease = 30s) {
  absl::StatusOr<ClaimResult> claim = queue.Claim(kind, worker, lease);
  EXPECT_TRUE(claim.ok()) << claim.status();
  EXPECT_TRUE(claim.ok() && claim->job.has_value()) << "nothing claimed by " << worker;
  return claim.ok() && claim->job.has_value() ? *claim->job : Job();
}

bool NothingToClaim(JobQueue& queue, JobKind kind, const std::string& worker) {
  absl::StatusOr<ClaimResult> claim = queue.Claim(kind, worker, 30s);
  EXPECT_TRUE(claim.ok()) << claim.status();
  return claim.ok() && !claim->job.has_value();
}

TEST(JobKind, NamesRoundTrip) {
  for (JobKind kind : {JobKind::kMerge, JobKind::kReconstruct}) {
    absl::StatusOr<JobKind> parsed = ParseJobKind(JobKindName(kind));
    ASSERT_TRUE(parsed.ok());
    EXPECT_EQ(*parsed, kind);
  }
  EXPECT_EQ(ParseJobKind("publish").status().code(), absl::StatusCode::kInvalidArgument);
}

TEST(LeaseLost, IsTellableFromOtherFailedPreconditions) {
  Job job;
  EXPECT_TRUE(IsLeaseLost(LeaseLostError(job)));
  EXPECT_FALSE(IsLeaseLost(absl::FailedPreconditionError("lease lost")));
  EXPECT_FALSE(IsLeaseLost(absl::OkStatus()));
}

TEST_F(JobQueueTest, ClaimsTheOldestJobOfTheKind) {
  JobQueue queue(NoBackoff(), &pool_);
  const int64_t first = InsertJob(JobKind::kMerge, TestTile(0));
  const int64_t other_kind = InsertJob(JobKind::kReconstruct, TestTile(1));
  const int64_t second = InsertJob(JobKind::kMerge, TestTile(2));

  const Job a = MustClaim(queue, JobKind::kMerge, "w1");
  EXPECT_EQ(a.job_id, first);
  EXPECT_EQ(a.kind, JobKind::kMerge);
  EXPECT_EQ(a.tile, TestTile(0));
  EXPECT_EQ(a.attempt, 1);
  EXPECT_EQ(a.max_attempts, 5);
  EXPECT_EQ(a.worker_id, "w1");
  EXPECT_TRUE(a.previous_error.empty());
  EXPECT_EQ(JobState(first), "running");
  EXPECT_EQ(Column(first, "lease_owner"), "w1");
  EXPECT_EQ(Count(absl::StrCat("SELECT count(*) FROM jobs WHERE job_id = ", first,
                               " AND lease_expires_at > now() + interval '29 seconds'")),
            1);

  EXPECT_EQ(MustClaim(queue, JobKind::kMerge, "w2").job_id, second);
  EXPECT_TRUE(NothingToClaim(queue, JobKind::kMerge, "w3"));
  EXPECT_EQ(MustClaim(queue, JobKind::kReconstruct, "w4").job_id, other_kind);
  EXPECT_EQ(queue.Claim(JobKind::kMerge, "", 1s).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(queue.Claim(JobKind::kMerge, "w5", 0ms).status().code(), absl::StatusCode::kInvalidArgument);
}

TEST_F(JobQueueTest, ReportsTheErrorsOfAClaimItTriedAgain) {
  JobQueue queue(NoBackoff(), &pool_);
  const int64_t job_id = InsertJob(JobKind::kMerge, TestTile(0));
  // The first try of the claim fails; the second, on a fresh connection, takes the job.
  FailTheNextJobUpdate();
  absl::StatusOr<ClaimResult> claim = queue.Claim(JobKind::kMerge, "w1", 30s);
  ASSERT_TRUE(claim.ok()) << claim.status();
  ASSERT_TRUE(claim->job.has_value());
  EXPECT_EQ(claim->job->job_id, job_id);
  EXPECT_EQ(claim->job->attempt, 1) << "the failed try's update was rolled back";
  ASSERT_EQ(claim->retried_errors.size(), 1u);
  EXPECT_TRUE(absl::StrContains(claim->retried_errors[0], "injected failure")) << claim->retried_errors[0];
  EXPECT_TRUE(absl::StrContains(claim->retried_errors[0], "ABORTED")) << claim->retried_errors[0];
  // A claim that needed no second try reports none.
  InsertJob(JobKind::kMerge, TestTile(1));
  absl::StatusOr<ClaimResult> clean = queue.Claim(JobKind::kMerge, "w2", 30s);
  ASSERT_TRUE(clean.ok()) << clean.status();
  ASSERT_TRUE(clean->job.has_value());
  EXPECT_TRUE(clean->retried_errors.empty());
}

TEST_F(JobQueueTest, ConcurrentClaimersTakeEveryJobExactlyOnce) {
  constexpr int kJobs = 80;
  constexpr int kClaimers = 8;
  std::set<int64_t> inserted;
  for (int i = 0; i < kJobs; ++i) inserted.insert(InsertJob(JobKind::kMerge, TestTile(i)));
  JobQueue queue(NoBackoff(), &pool_);
  std::mutex mutex;
  std::vector<int64_t> claimed;
  std::atomic<int> errors{0};
  std::vector<std::thread> threads;
  for (int c = 0; c < kClaimers; ++c) {
    threads.emplace_back([&, c] {
      while (true) {
        absl::StatusOr<ClaimResult> claim = queue.Claim(JobKind::kMerge, absl::StrCat("w", c), 30s);
        if (!claim.ok()) {
          ++errors;
          return;
        }
        if (!claim->job.has_value()) return;
        std::lock_guard<std::mutex> lock(mutex);
        claimed.push_back(claim->job->job_id);
      }
    });
  }
  for (std::thread& thread : threads) thread.join();
  EXPECT_EQ(errors.load(), 0);
  ASSERT_EQ(claimed.size(), static_cast<size_t>(kJobs));
  EXPECT_EQ(std::set<int64_t>(claimed.begin(), claimed.end()), inserted);
  EXPECT_EQ(Count("SELECT count(*) FROM jobs WHERE state = 'running' AND attempts = 1"), kJobs);
}

TEST_F(JobQueueTest, ANewJobForAHeldTileWaitsUntilTheRunningOneEnds) {
  JobQueue queue(NoBackoff(), &pool_);
  const geo::TileKey tile = TestTile(0);
  const int64_t first = InsertJob(JobKind::kMerge, tile);
  const Job running = MustClaim(queue, JobKind::kMerge, "w1");
  ASSERT_EQ(running.job_id, first);

  // New input for the tile while its job runs: a pending job that nobody may claim yet.
  absl::StatusOr<bool> enqueued = queue.Enqueue(JobKind::kMerge, tile);
  ASSERT_TRUE(enqueued.ok()) << enqueued.status();
  EXPECT_TRUE(*enqueued);
  enqueued = queue.Enqueue(JobKind::kMerge, tile);
  ASSERT_TRUE(enqueued.ok());
  EXPECT_FALSE(*enqueued) << "joins the pending job";
  EXPECT_TRUE(NothingToClaim(queue, JobKind::kMerge, "w2"));
  // Another kind on the same tile is independent.
  InsertJob(JobKind::kReconstruct, tile);
  MustClaim(queue, JobKind::kReconstruct, "r1");

  ASSERT_TRUE(queue.Complete(running, nullptr).ok());
  const Job next = MustClaim(queue, JobKind::kMerge, "w2");
  EXPECT_NE(next.job_id, first);
  EXPECT_EQ(next.tile, tile);
}

TEST_F(JobQueueTest, AnExpiredJobIsRetakenBeforeTheTilesPendingJob) {
  JobQueue queue(NoBackoff(), &pool_);
  const geo::TileKey tile = TestTile(0);
  const int64_t first = InsertJob(JobKind::kMerge, tile);
  MustClaim(queue, JobKind::kMerge, "w1", 300ms);
  ASSERT_TRUE(queue.Enqueue(JobKind::kMerge, tile).ok());
  std::this_thread::sleep_for(400ms);
  // Both are claimable by state, but the expired one still holds the tile.
  const Job retaken = MustClaim(queue, JobKind::kMerge, "w2");
  EXPECT_EQ(retaken.job_id, first);
  EXPECT_TRUE(NothingToClaim(queue, JobKind::kMerge, "w3"));
}

TEST_F(JobQueueTest, HammeredWorkersNeverShareATile) {
  constexpr int kTiles = 4;
  constexpr int kWorkers = 6;
  for (int t = 0; t < kTiles; ++t) AddTile(TestTile(t));
  JobQueue queue(NoBackoff(), &pool_);
  std::atomic<bool> stop{false};
  std::atomic<int> overlaps{0}, completed{0}, failed{0}, errors{0};
  std::mutex mutex;
  std::map<int64_t, std::string> holder_of_tile;  // by tile x

  std::thread producer([&] {
    std::mt19937 random(7);
    while (!stop) {
      if (!queue.Enqueue(JobKind::kMerge, TestTile(static_cast<int>(random() % kTiles))).ok()) ++errors;
      std::this_thread::sleep_for(1ms);
    }
  });
  std::vector<std::thread> workers;
  for (int w = 0; w < kWorkers; ++w) {
    workers.emplace_back([&, w] {
      const std::string id = absl::StrCat("w", w);
      std::mt19937 random(w);
      while (!stop) {
        absl::StatusOr<ClaimResult> claim = queue.Claim(JobKind::kMerge, id, 10s);
        if (!claim.ok()) {
          ++errors;
          continue;
        }
        if (!claim->job.has_value()) {
          std::this_thread::sleep_for(1ms);
          continue;
        }
        const Job job = *claim->job;
        {
          std::lock_guard<std::mutex> lock(mutex);
          auto [it, fresh] = holder_of_tile.emplace(job.tile.x, id);
          if (!fresh) ++overlaps;
        }
        std::this_thread::sleep_for(std::chrono::microseconds(random() % 3000));
        {
          // Let go before the job ends: another worker may take the tile right after.
          std::lock_guard<std::mutex> lock(mutex);
          if (holder_of_tile[job.tile.x] == id) holder_of_tile.erase(job.tile.x);
        }
        if (random() % 5 == 0) {
          if (queue.Fail(job, "flaky").ok()) ++failed;
          else ++errors;
        } else {
          absl::Status done = queue.Complete(job, [&](db::Connection& conn) {
            return conn
                .Exec("UPDATE tiles SET version = version + 1 WHERE z = $1 AND x = $2 AND y = $3",
                      {Int(job.tile.z), Int(job.tile.x), Int(job.tile.y)})
                .status();
          });
          if (done.ok()) ++completed;
          else ++errors;
        }
      }
    });
  }
  std::this_thread::sleep_for(2500ms);
  stop = true;
  producer.join();
  for (std::thread& worker : workers) worker.join();
  EXPECT_EQ(overlaps.load(), 0);
  EXPECT_EQ(errors.load(), 0);
  EXPECT_GT(completed.load(), 20);
  EXPECT_GT(failed.load(), 0);
  EXPECT_EQ(Count("SELECT coalesce(sum(version), 0) FROM tiles"), completed.load());
  EXPECT_EQ(Count("SELECT count(*) FROM jobs WHERE state = 'done'"), completed.load());
}

TEST_F(JobQueueTest, AnExpiredLeaseIsTakenAndTheFirstWorkerCannotPublish) {
  JobQueue queue(NoBackoff(), &pool_);
  const geo::TileKey tile = TestTile(0);
  const int64_t job_id = InsertJob(JobKind::kMerge, tile);
  const Job stale = MustClaim(queue, JobKind::kMerge, "w1", 300ms);
  // Expired but not taken yet: still the worker's.
  std::this_thread::sleep_for(400ms);
  ASSERT_TRUE(queue.Heartbeat(stale, 300ms).ok());
  std::this_thread::sleep_for(400ms);

  const Job fresh = MustClaim(queue, JobKind::kMerge, "w2", 30s);
  EXPECT_EQ(fresh.job_id, job_id);
  EXPECT_EQ(fresh.attempt, 2);
  EXPECT_TRUE(absl::StrContains(fresh.previous_error, "lease of w1 expired during attempt 1")) << fresh.previous_error;

  EXPECT_TRUE(IsLeaseLost(queue.Heartbeat(stale, 300ms)));
  bool wrote = false;
  const absl::Status stale_done = queue.Complete(stale, [&](db::Connection& conn) {
    wrote = true;
    return SetVersion(conn, tile, 666);
  });
  EXPECT_TRUE(IsLeaseLost(stale_done)) << stale_done;
  EXPECT_FALSE(wrote);
  EXPECT_TRUE(IsLeaseLost(queue.Fail(stale, "late").status()));
  EXPECT_TRUE(IsLeaseLost(queue.Release(stale)));
  EXPECT_EQ(TileVersion(tile), 0);
  EXPECT_EQ(JobState(job_id), "running");
  EXPECT_EQ(Column(job_id, "lease_owner"), "w2");

  ASSERT_TRUE(queue.Complete(fresh, [&](db::Connection& conn) { return SetVersion(conn, tile, 7); }).ok());
  EXPECT_EQ(TileVersion(tile), 7);
  EXPECT_EQ(JobState(job_id), "done");
  EXPECT_TRUE(IsLeaseLost(queue.Heartbeat(fresh, 1s))) << "a done job has no lease";
}

TEST_F(JobQueueTest, TheAttemptFencesAWorkerThatRetookItsOwnJob) {
  JobQueue queue(NoBackoff(), &pool_);
  InsertJob(JobKind::kMerge, TestTile(0));
  const Job first = MustClaim(queue, JobKind::kMerge, "w1", 200ms);
  std::this_thread::sleep_for(300ms);
  const Job second = MustClaim(queue, JobKind::kMerge, "w1", 30s);  // e.g. restarted, same id
  EXPECT_EQ(second.attempt, 2);
  EXPECT_TRUE(IsLeaseLost(queue.Heartbeat(first, 1s)));
  EXPECT_TRUE(IsLeaseLost(queue.Complete(first, nullptr)));
  EXPECT_TRUE(queue.Heartbeat(second, 1s).ok());
}

TEST_F(JobQueueTest, CountsAttemptsAndParksAJobThatKeepsFailing) {
  JobQueue queue(NoBackoff(), &pool_);
  const int64_t job_id = InsertJob(JobKind::kMerge, TestTile(0), /*max_attempts=*/3);
  for (int attempt = 1; attempt <= 3; ++attempt) {
    const Job job = MustClaim(queue, JobKind::kMerge, "w1");
    EXPECT_EQ(job.attempt, attempt);
    EXPECT_EQ(job.previous_error, attempt == 1 ? "" : absl::StrCat("boom ", attempt - 1));
    absl::StatusOr<FailOutcome> outcome = queue.Fail(job, absl::StrCat("boom ", attempt));
    ASSERT_TRUE(outcome.ok()) << outcome.status();
    EXPECT_EQ(*outcome, attempt < 3 ? FailOutcome::kRetry : FailOutcome::kParked);
    EXPECT_EQ(JobState(job_id), attempt < 3 ? "pending" : "failed");
  }
  EXPECT_EQ(Column(job_id, "attempts"), "3");
  EXPECT_EQ(Column(job_id, "last_error"), "boom 3");
  EXPECT_TRUE(NothingToClaim(queue, JobKind::kMerge, "w2"));
  // A parked job does not block the tile.
  ASSERT_TRUE(queue.Enqueue(JobKind::kMerge, TestTile(0)).ok());
  EXPECT_EQ(MustClaim(queue, JobKind::kMerge, "w2").attempt, 1);
}

TEST_F(JobQueueTest, ParksAJobWhoseLastLeaseExpired) {
  JobQueue queue(NoBackoff(), &pool_);
  const int64_t job_id = InsertJob(JobKind::kMerge, TestTile(0), /*max_attempts=*/1);
  const int64_t behind = InsertJob(JobKind::kMerge, TestTile(1));
  MustClaim(queue, JobKind::kMerge, "w1", 200ms);
  std::this_thread::sleep_for(300ms);
  absl::StatusOr<ClaimResult> claim = queue.Claim(JobKind::kMerge, "w2", 30s);
  ASSERT_TRUE(claim.ok()) << claim.status();
  ASSERT_EQ(claim->parked.size(), 1u);
  EXPECT_EQ(claim->parked[0].job_id, job_id);
  EXPECT_EQ(claim->parked[0].attempts, 1);
  EXPECT_EQ(claim->parked[0].error, "lease of w1 expired during attempt 1");
  ASSERT_TRUE(claim->job.has_value()) << "the same claim goes on to the next job";
  EXPECT_EQ(claim->job->job_id, behind);
  EXPECT_EQ(JobState(job_id), "failed");
  EXPECT_EQ(Column(job_id, "last_error"), "lease of w1 expired during attempt 1");
}

TEST_F(JobQueueTest, RetriesAfterTheBackoff) {
  JobQueue::Options options;
  options.retry_backoff = 300ms;
  JobQueue queue(options, &pool_);
  InsertJob(JobKind::kMerge, TestTile(0));
  ASSERT_TRUE(queue.Fail(MustClaim(queue, JobKind::kMerge, "w1"), "transient").ok());
  EXPECT_TRUE(NothingToClaim(queue, JobKind::kMerge, "w1"));
  std::this_thread::sleep_for(400ms);
  EXPECT_EQ(MustClaim(queue, JobKind::kMerge, "w1").attempt, 2);

  JobQueue::Options bad;
  bad.max_retry_backoff = 1ms;
  EXPECT_FALSE(bad.Validate().ok());
  EXPECT_TRUE(JobQueue::Options().Validate().ok());
}

TEST_F(JobQueueTest, AFailedJobIsRetriedBeforeTheTilesNewerJob) {
  JobQueue queue(NoBackoff(), &pool_);
  const geo::TileKey tile = TestTile(0);
  const int64_t first = InsertJob(JobKind::kMerge, tile);
  const Job job = MustClaim(queue, JobKind::kMerge, "w1");
  ASSERT_TRUE(queue.Enqueue(JobKind::kMerge, tile).ok());
  absl::StatusOr<FailOutcome> outcome = queue.Fail(job, "boom");
  ASSERT_TRUE(outcome.ok()) << outcome.status();
  EXPECT_EQ(*outcome, FailOutcome::kRetry);
  const Job retry = MustClaim(queue, JobKind::kMerge, "w2");
  EXPECT_EQ(retry.job_id, first);
  EXPECT_EQ(retry.attempt, 2);
  EXPECT_EQ(retry.previous_error, "boom");
  EXPECT_TRUE(NothingToClaim(queue, JobKind::kMerge, "w3"));
  ASSERT_TRUE(queue.Complete(retry, nullptr).ok());
  EXPECT_NE(MustClaim(queue, JobKind::kMerge, "w3").job_id, first);
}

TEST_F(JobQueueTest, AReleasedJobIsClaimableAtOnceWithoutCountingTheAttempt) {
  JobQueue::Options options;
  options.retry_backoff = 10s;  // not applied to a release
  JobQueue queue(options, &pool_);
  const int64_t job_id = InsertJob(JobKind::kMerge, TestTile(0));
  ASSERT_TRUE(queue.Release(MustClaim(queue, JobKind::kMerge, "w1")).ok());
  EXPECT_EQ(JobState(job_id), "pending");
  EXPECT_EQ(Column(job_id, "attempts"), "0");
  const Job again = MustClaim(queue, JobKind::kMerge, "w2");
  EXPECT_EQ(again.job_id, job_id);
  EXPECT_EQ(again.attempt, 1);
  // With a newer job waiting for the tile, the released one keeps its place before it.
  ASSERT_TRUE(queue.Enqueue(JobKind::kMerge, TestTile(0)).ok());
  ASSERT_TRUE(queue.Release(again).ok());
  const Job third = MustClaim(queue, JobKind::kMerge, "w3");
  EXPECT_EQ(third.job_id, job_id);
  EXPECT_EQ(third.attempt, 1);
}

TEST_F(JobQueueTest, CompletePublishesTheWritesAtomicallyWithTheJobState) {
  JobQueue queue(NoBackoff(), &pool_);
  const geo::TileKey tile = TestTile(0);
  const int64_t job_id = InsertJob(JobKind::kMerge, tile);
  const Job job = MustClaim(queue, JobKind::kMerge, "w1");

  // A failing write rolls back what was written before it, and the job stays leased.
  absl::Status failed = queue.Complete(
      job,
      [&](db::Connection& conn) -> absl::Status {
        if (absl::Status written = SetVersion(conn, tile, 3); !written.ok()) return written;
        return absl::DataLossError("cannot encode poses");
      },
      JobQueue::CompleteOptions{JobKind::kReconstruct});
  EXPECT_EQ(failed.code(), absl::StatusCode::kDataLoss);
  EXPECT_EQ(TileVersion(tile), 0);
  EXPECT_EQ(JobState(job_id), "running");
  EXPECT_EQ(Count("SELECT count(*) FROM jobs WHERE kind = 'reconstruct'"), 0) << "no follow-up either";
  // So does a failing statement, and a throwing callback.
  EXPECT_FALSE(
      queue.Complete(job, [](db::Connection& conn) { return conn.Exec("SELECT * FROM nowhere").status(); }).ok());
  EXPECT_EQ(queue.Complete(job, [&](db::Connection& conn) -> absl::Status {
                   (void)SetVersion(conn, tile, 4);
                   throw std::runtime_error("oops");
                 }).code(),
            absl::StatusCode::kInternal);
  EXPECT_EQ(TileVersion(tile), 0);
  ASSERT_TRUE(queue.Heartbeat(job, 30s).ok()) << "the lease survives failed publishing";

  ASSERT_TRUE(queue.Complete(job, [&](db::Connection& conn) { return SetVersion(conn, tile, 5); }).ok());
  EXPECT_EQ(TileVersion(tile), 5);
  EXPECT_EQ(JobState(job_id), "done");
  EXPECT_EQ(Column(job_id, "lease_expires_at"), "");
}

TEST_F(JobQueueTest, CompleteEnqueuesAndAnnouncesTheFollowUp) {
  JobQueue queue(NoBackoff(), &pool_);
  const geo::TileKey tile = TestTile(0);
  InsertJob(JobKind::kMerge, tile);
  absl::StatusOr<db::Connection> listener = db::testing::TestDatabase::Get().Connect();
  ASSERT_TRUE(listener.ok());
  ASSERT_TRUE(listener->ExecScript(absl::StrCat("LISTEN ", kJobsChannel)).ok());

  ASSERT_TRUE(queue.Complete(MustClaim(queue, JobKind::kMerge, "m1"), nullptr,
                             JobQueue::CompleteOptions{JobKind::kReconstruct})
                  .ok());
  auto notifications = listener->WaitForNotifications(5s);
  ASSERT_TRUE(notifications.ok());
  ASSERT_FALSE(notifications->empty());
  EXPECT_EQ((*notifications)[0].first, kJobsChannel);
  EXPECT_EQ((*notifications)[0].second, "reconstruct");
  const Job reconstruct = MustClaim(queue, JobKind::kReconstruct, "r1");
  EXPECT_EQ(reconstruct.tile, tile);

  // A second merge while the reconstruct job runs: its follow-up waits as one pending job.
  for (int i = 0; i < 2; ++i) {
    InsertJob(JobKind::kMerge, tile);
    ASSERT_TRUE(queue.Complete(MustClaim(queue, JobKind::kMerge, "m1"), nullptr,
                               JobQueue::CompleteOptions{JobKind::kReconstruct})
                    .ok());
  }
  EXPECT_EQ(Count("SELECT count(*) FROM jobs WHERE kind = 'reconstruct' AND state = 'pending'"), 1);
  EXPECT_TRUE(NothingToClaim(queue, JobKind::kReconstruct, "r2"));
  ASSERT_TRUE(queue.Complete(reconstruct, nullptr).ok());
  MustClaim(queue, JobKind::kReconstruct, "r2");
}

}  // namespace
}  // namespace semedge::jobs
