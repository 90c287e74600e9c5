// The merge worker against a real PostGIS: the tile store, merging every tile of ingested
// drives, and a worker process killed in the middle of a job.

#include "services/merge/tile_merger.h"

#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <thread>

#include <gtest/gtest.h>

#include "absl/strings/str_cat.h"
#include "clients/vehicle_sim/app/world_spec.h"
#include "common/db/test_database.h"
#include "common/jobs/job_queue.h"
#include "common/jobs/worker.h"
#include "common/util/logging.h"
#include "services/merge/merge_test_util.h"
#include "services/merge/tile_frame.h"
#include "services/merge/tile_store.h"
#include "services/merge/worker_test_util.h"
#include "tools/eval/scenario/service_process.h"

namespace semedge::merge {
namespace {

namespace fs = std::filesystem;
using db::testing::TestDatabase;

constexpr uint64_t kRecorderSeeds[] = {28, 266};
constexpr double kKmPerSession = 0.6;

geo::TileKey TileAt(int64_t x, int64_t y) { return geo::TileKey{geo::kProcessingZoom, x, y}; }

absl::Status InsertTile(db::Connection& conn, const geo::TileKey& tile) {
  return conn
      .Exec("INSERT INTO tiles (z, x, y, bounds) VALUES ($1, $2, $3, ST_Transform(ST_TileEnvelope($1, $2, $3), 4326))",
            {db::Param::Text(absl::StrCat(tile.z)), db::Param::Text(absl::StrCat(tile.x)),
             db::Param::Text(absl::StrCat(tile.y))})
      .status();
}

GlobalPose Pose(double longitude_deg, double latitude_deg, double altitude_m, double yaw_rad) {
  GlobalPose pose;
  pose.position = geo::Wgs84{latitude_deg, longitude_deg, altitude_m};
  pose.enu_from_vehicle = Eigen::Quaterniond(Eigen::AngleAxisd(yaw_rad, Eigen::Vector3d::UnitZ()));
  return pose;
}

void ExpectSamePoses(const std::map<KeyframeId, GlobalPose>& expected,
                     const std::map<KeyframeId, GlobalPose>& actual,
                     const std::string& what) {
  ASSERT_EQ(expected.size(), actual.size()) << what;
  for (const auto& [id, pose] : expected) {
    auto found = actual.find(id);
    ASSERT_NE(found, actual.end()) << what << ": " << id.ToString();
    EXPECT_EQ(found->second.position.longitude_deg, pose.position.longitude_deg) << what << ": " << id.ToString();
    EXPECT_EQ(found->second.position.latitude_deg, pose.position.latitude_deg) << what << ": " << id.ToString();
    EXPECT_EQ(found->second.position.altitude_m, pose.position.altitude_m) << what << ": " << id.ToString();
    EXPECT_EQ(found->second.enu_from_vehicle.coeffs(), pose.enu_from_vehicle.coeffs()) << what << ": " << id.ToString();
  }
}

class TileStoreTest : public ::testing::Test {
 protected:
  void SetUp() override { ASSERT_TRUE(TestDatabase::Get().Reset().ok()); }
};

TEST_F(TileStoreTest, PosesRoundTripExactlyAndReplaceTheOlderVersion) {
  absl::StatusOr<db::Connection> conn = TestDatabase::Get().Connect();
  ASSERT_TRUE(conn.ok()) << conn.status();
  // Submaps the poses refer to (aligned_poses.submap_id is a foreign key).
  ASSERT_TRUE(conn->ExecScript(
                    "INSERT INTO submaps (submap_id, vehicle_id, session_id, sequence, format_version,"
                    " content_sha256, blob, blob_bytes, keyframe_count, landmark_count, contour_count, length_m,"
                    " footprint, track, captured_at) SELECT id, 'car', 's', 0, 1, repeat('0', 64), '', 0, 0, 0,"
                    " 0, 0, ST_MakeEnvelope(9.5, 47.1, 9.6, 47.2, 4326),"
                    " ST_GeomFromText('LINESTRING Z (9.5 47.1 0, 9.6 47.2 0)', 4326), now()"
                    " FROM unnest(ARRAY['a', 'b \"quoted\", with comma']) AS u(id)")
                  .ok());
  const geo::TileKey tile = TileAt(34500, 23000);
  ASSERT_TRUE(InsertTile(*conn, tile).ok());

  absl::StatusOr<StoredPoses> none = LoadAlignedPoses(*conn, tile);
  ASSERT_TRUE(none.ok()) << none.status();
  EXPECT_EQ(none->merge_version, 0);
  EXPECT_TRUE(none->poses.empty());

  const std::map<KeyframeId, GlobalPose> first = {{{"a", 0}, Pose(9.5212345678901234, 47.1398765432109876, 455.123456789, 0.3)},
                                                  {{"a", 1}, Pose(9.52124, 47.13988, 455.2, 0.31)}};
  const std::map<KeyframeId, GlobalPose> second = {
      {{"a", 0}, Pose(9.5212345678901299, 47.13987654321, 455.12, 0.30001)},
      {{"b \"quoted\", with comma", 7}, Pose(9.5213, 47.1399, 456.0, -2.9)}};
  absl::StatusOr<int64_t> v1 = WriteAlignedPoses(*conn, tile, first);
  ASSERT_TRUE(v1.ok()) << v1.status();
  absl::StatusOr<int64_t> v2 = WriteAlignedPoses(*conn, tile, second);
  ASSERT_TRUE(v2.ok()) << v2.status();
  EXPECT_EQ(*v1, 1);
  EXPECT_EQ(*v2, 2);

  absl::StatusOr<StoredPoses> loaded = LoadAlignedPoses(*conn, tile);
  ASSERT_TRUE(loaded.ok()) << loaded.status();
  EXPECT_EQ(loaded->merge_version, 2);
  ExpectSamePoses(second, loaded->poses, "second version");
  absl::StatusOr<db::Result> rows = conn->Exec("SELECT count(*), min(tile_version) FROM aligned_poses");
  ASSERT_TRUE(rows.ok());
  EXPECT_EQ(rows->GetInt64(0, 0), 2) << "the first version's rows were removed";
  EXPECT_EQ(rows->GetInt64(0, 1), 2);

  // A non-finite pose is refused before anything is written.
  std::map<KeyframeId, GlobalPose> bad = second;
  bad[{"a", 3}] = Pose(std::nan(""), 47.1, 0, 0);
  absl::StatusOr<int64_t> refused = WriteAlignedPoses(*conn, tile, bad);
  EXPECT_EQ(refused.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(refused.status().message().find("poses[a#3]"), std::string::npos) << refused.status();
  loaded = LoadAlignedPoses(*conn, tile);
  ASSERT_TRUE(loaded.ok());
  EXPECT_EQ(loaded->merge_version, 2);

  // No tiles row: NOT_FOUND.
  EXPECT_EQ(WriteAlignedPoses(*conn, TileAt(1, 1), first).status().code(), absl::StatusCode::kNotFound);
}

TEST(TileBoundsWithMargin, GrowsByTheMarginInMetres) {
  const geo::TileKey tile = geo::TileContaining(9.52, 47.14, geo::kProcessingZoom);
  const geo::LonLatBox bounds = geo::TileBounds(tile);
  const geo::LonLatBox grown = TileBoundsWithMargin(tile, 100.0);
  const TileFrame frame(geo::Wgs84{bounds.min_latitude_deg, bounds.min_longitude_deg, 0.0});
  const Eigen::Vector3d corner = frame.ToTile(geo::Wgs84{grown.min_latitude_deg, grown.min_longitude_deg, 0.0});
  EXPECT_NEAR(corner.x(), -100.0, 0.2);
  EXPECT_NEAR(corner.y(), -100.0, 0.2);
}

// Drives of the built-in town, recorded once for the suite, stored through the ingest core.
class TileMergerTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    absl::StatusOr<vehicle_sim::World> world = vehicle_sim::BuildWorld(vehicle_sim::WorldSpec{});
    ASSERT_TRUE(world.ok()) << world.status();
    world_ = new vehicle_sim::World(std::move(*world));
    root_ = new fs::path(fs::temp_directory_path() / absl::StrCat("semedge-merge-worker-", getpid()));
    recording_ = new testing::Recording();
    for (uint64_t seed : kRecorderSeeds) {
      const fs::path dir = *root_ / absl::StrCat("seed", seed);
      absl::StatusOr<testing::Recording> recorded = testing::RecordSessions(*world_, seed, 2, kKmPerSession, dir);
      ASSERT_TRUE(recorded.ok()) << recorded.status();
      testing::Append(std::move(*recorded), recording_);
    }
  }

  static void TearDownTestSuite() {
    if (root_ != nullptr) fs::remove_all(*root_);
    delete recording_;
    delete root_;
    delete world_;
  }

  void SetUp() override {
    ASSERT_NE(recording_, nullptr) << "no recording";
    ASSERT_TRUE(TestDatabase::Get().Reset().ok());
  }

  // Stores every recorded submap as an upload would; returns the tiles that got merge jobs.
  static std::set<geo::TileKey> IngestAll(db::ConnectionPool* pool) {
    absl::StatusOr<std::set<geo::TileKey>> tiles = testing::IngestRecordedSubmaps(pool, root_->string());
    EXPECT_TRUE(tiles.ok()) << tiles.status();
    return tiles.ok() ? *tiles : std::set<geo::TileKey>();
  }

  static bool WaitForMerges(db::Connection& conn, std::chrono::seconds timeout) {
    return testing::WaitForJobs(conn, "merge", timeout);
  }

  static std::map<geo::TileKey, StoredPoses> AllPoses(db::Connection& conn, const std::set<geo::TileKey>& tiles) {
    std::map<geo::TileKey, StoredPoses> poses;
    for (const geo::TileKey& tile : tiles) {
      absl::StatusOr<StoredPoses> stored = LoadAlignedPoses(conn, tile);
      EXPECT_TRUE(stored.ok()) << stored.status();
      if (stored.ok()) poses[tile] = std::move(*stored);
    }
    return poses;
  }

  static vehicle_sim::World* world_;
  static fs::path* root_;
  static testing::Recording* recording_;
};

vehicle_sim::World* TileMergerTest::world_ = nullptr;
fs::path* TileMergerTest::root_ = nullptr;
testing::Recording* TileMergerTest::recording_ = nullptr;

TEST_F(TileMergerTest, LoadsTheSubmapsThatReachTheTile) {
  db::ConnectionPool pool(TestDatabase::Get().conninfo(), 2);
  const std::set<geo::TileKey> tiles = IngestAll(&pool);
  ASSERT_GE(tiles.size(), 1u);
  absl::StatusOr<db::Connection> conn = TestDatabase::Get().Connect();
  ASSERT_TRUE(conn.ok());
  for (const geo::TileKey& tile : tiles) {
    absl::StatusOr<TileSubmaps> loaded = LoadTileSubmaps(*conn, tile, 0.0);
    ASSERT_TRUE(loaded.ok()) << loaded.status();
    // Every member of the tile (submap_tiles, written by ingest) is loaded, decoded.
    absl::StatusOr<db::Result> members =
        conn->Exec("SELECT submap_id FROM submap_tiles WHERE z = $1 AND x = $2 AND y = $3 ORDER BY submap_id",
                   {db::Param::Text(absl::StrCat(tile.z)), db::Param::Text(absl::StrCat(tile.x)),
                    db::Param::Text(absl::StrCat(tile.y))});
    ASSERT_TRUE(members.ok());
    std::vector<std::string> ids;
    for (const submap::Submap& s : loaded->submaps) ids.push_back(s.submap_id);
    std::vector<std::string> expected;
    for (int r = 0; r < members->rows(); ++r) expected.emplace_back(members->Get(r, 0));
    EXPECT_EQ(ids, expected) << tile.ToString();
    EXPECT_GT(loaded->compressed_bytes, 0);
    for (const submap::Submap& s : loaded->submaps) EXPECT_FALSE(s.keyframes.empty());
  }
  // A tile far away loads nothing.
  absl::StatusOr<TileSubmaps> far = LoadTileSubmaps(*conn, TileAt(100, 100), 40.0);
  ASSERT_TRUE(far.ok());
  EXPECT_TRUE(far->submaps.empty());
}

// A worker merges many tiles one after the other: each tile's poses must not depend on
// which tiles the process merged before (a retried job lands on a worker with another past).
TEST_F(TileMergerTest, ATilesPosesDoNotDependOnWhatTheProcessMergedBefore) {
  db::ConnectionPool pool(TestDatabase::Get().conninfo(), 2);
  const std::set<geo::TileKey> tiles = IngestAll(&pool);
  ASSERT_GE(tiles.size(), 2u);
  TileMerger merger(TileMerger::Options(), &pool, util::NullLogger());
  std::map<geo::TileKey, std::map<KeyframeId, GlobalPose>> forward;
  for (const geo::TileKey& tile : tiles) {
    TileMerger::Outcome outcome;
    absl::StatusOr<std::map<KeyframeId, GlobalPose>> poses = merger.MergeTile(tile, nullptr, &outcome);
    ASSERT_TRUE(poses.ok()) << poses.status();
    forward[tile] = *std::move(poses);
  }
  for (auto it = tiles.rbegin(); it != tiles.rend(); ++it) {
    TileMerger::Outcome outcome;
    absl::StatusOr<std::map<KeyframeId, GlobalPose>> poses = merger.MergeTile(*it, nullptr, &outcome);
    ASSERT_TRUE(poses.ok()) << poses.status();
    ExpectSamePoses(forward[*it], *poses, it->ToString());
  }
}

// Two workers merge every tile once; each tile's poses and its reconstruct job are there,
// and the merge brought the keyframes closer to the truth than their GPS-anchored submaps.
TEST_F(TileMergerTest, WorkersMergeEveryTileAndEnqueueItsReconstruction) {
  db::ConnectionPool pool(TestDatabase::Get().conninfo(), 8);
  const std::set<geo::TileKey> tiles = IngestAll(&pool);
  jobs::JobQueue queue(jobs::JobQueue::Options(), &pool);
  TileMerger merger(TileMerger::Options(), &pool, util::NullLogger());
  std::vector<std::unique_ptr<jobs::Worker>> workers;
  for (int i = 0; i < 2; ++i) {
    jobs::Worker::Options options;
    options.kind = jobs::JobKind::kMerge;
    options.worker_id = absl::StrCat("merge-test-", i);
    options.poll_interval = std::chrono::milliseconds(200);
    workers.push_back(std::make_unique<jobs::Worker>(
        options, &queue, [&](const jobs::Job& job, const jobs::JobControl& control) { return merger.Run(job, control); },
        util::NullLogger()));
    ASSERT_TRUE(workers.back()->Start().ok());
  }
  absl::StatusOr<db::Connection> conn = TestDatabase::Get().Connect();
  ASSERT_TRUE(conn.ok());
  ASSERT_TRUE(WaitForMerges(*conn, std::chrono::seconds(120)));
  int64_t completed = 0;
  for (auto& worker : workers) completed += worker->Stop(jobs::Worker::StopMode::kFinish).completed;
  EXPECT_EQ(completed, static_cast<int64_t>(tiles.size()));
  EXPECT_EQ(testing::CountJobs(*conn, "kind = 'merge' AND state = 'failed'"), 0);
  EXPECT_EQ(testing::CountJobs(*conn, "kind = 'reconstruct' AND state = 'pending'"), static_cast<int64_t>(tiles.size()));

  std::vector<double> merged_errors, initial_errors;
  for (const auto& [tile, stored] : AllPoses(*conn, tiles)) {
    EXPECT_EQ(stored.merge_version, 1) << tile.ToString();
    EXPECT_FALSE(stored.poses.empty()) << tile.ToString();
    const TileFrame frame = TileFrame::ForTile(tile);
    const std::map<KeyframeId, geo::Rigid3d> truth = testing::TruthInTile(*recording_, *world_, frame);
    for (const auto& [id, pose] : stored.poses) {
      auto true_pose = truth.find(id);
      ASSERT_NE(true_pose, truth.end()) << id.ToString();
      merged_errors.push_back((frame.FromGlobal(pose).translation - true_pose->second.translation).head<2>().norm());
    }
  }
  // The same keyframes as their submaps placed them (anchor and frontend poses).
  for (const submap::Submap& s : recording_->submaps) {
    const TileFrame frame = TileFrame::ForTile(*tiles.begin());
    const std::map<KeyframeId, geo::Rigid3d> truth = testing::TruthInTile(*recording_, *world_, frame);
    const geo::Rigid3d tile_from_anchor = frame.TileFromAnchor(s.anchor);
    for (size_t k = 0; k < s.keyframes.size(); ++k) {
      auto true_pose = truth.find(KeyframeId{s.submap_id, static_cast<int>(k)});
      if (true_pose == truth.end()) continue;
      const Eigen::Vector3d initial = (tile_from_anchor * s.keyframes[k].anchor_from_vehicle).translation;
      initial_errors.push_back((initial - true_pose->second.translation).head<2>().norm());
    }
  }
  const testing::ErrorStats merged = testing::Stats(merged_errors);
  const testing::ErrorStats initial = testing::Stats(initial_errors);
  std::cout << "absolute horizontal error: submaps " << initial.ToString() << "\n"
            << "                           merged " << merged.ToString() << "\n";
  EXPECT_LT(merged.mean_m, 0.8 * initial.mean_m);
}

// A worker process killed with SIGKILL in the middle of a job: after its lease runs out
// another worker takes the job, and the stored result equals that of an undisturbed run.
TEST_F(TileMergerTest, AKilledWorkersJobIsFinishedByAnotherWithTheSameResult) {
  const std::string program = std::string(SEMEDGE_BIN_DIR) + "/semedge-merge";
  const fs::path logs = *root_ / "logs";
  fs::create_directories(logs);
  const std::string db_flag = "--db_url=" + TestDatabase::Get().conninfo();
  auto start_worker = [&](const std::string& name) {
    absl::StatusOr<std::unique_ptr<eval::ServiceProcess>> process = eval::ServiceProcess::Start(
        name, program, {db_flag, "--worker_id=" + name, "--lease_s=2", "--poll_ms=100", "--log_level=warn"},
        (logs / (name + ".log")).string());
    EXPECT_TRUE(process.ok()) << process.status();
    return process.ok() ? std::move(*process) : nullptr;
  };

  // Undisturbed.
  std::map<geo::TileKey, StoredPoses> undisturbed;
  std::set<geo::TileKey> tiles;
  {
    db::ConnectionPool pool(TestDatabase::Get().conninfo(), 2);
    tiles = IngestAll(&pool);
    std::unique_ptr<eval::ServiceProcess> worker = start_worker("calm");
    ASSERT_NE(worker, nullptr);
    absl::StatusOr<db::Connection> conn = TestDatabase::Get().Connect();
    ASSERT_TRUE(conn.ok());
    ASSERT_TRUE(WaitForMerges(*conn, std::chrono::seconds(120))) << worker->LogTail();
    EXPECT_TRUE(worker->Stop().ok());
    undisturbed = AllPoses(*conn, tiles);
  }

  // Again from scratch, with the first worker killed as soon as it holds a job.
  ASSERT_TRUE(TestDatabase::Get().Reset().ok());
  db::ConnectionPool pool(TestDatabase::Get().conninfo(), 2);
  ASSERT_EQ(IngestAll(&pool), tiles);
  absl::StatusOr<db::Connection> conn = TestDatabase::Get().Connect();
  ASSERT_TRUE(conn.ok());
  std::unique_ptr<eval::ServiceProcess> victim = start_worker("victim");
  ASSERT_NE(victim, nullptr);
  absl::StatusOr<int64_t> killed =
      testing::KillWhileHoldingJob(*conn, "merge", "victim", victim.get(), std::chrono::seconds(60));
  ASSERT_TRUE(killed.ok()) << killed.status();
  const int64_t killed_job = *killed;
  absl::StatusOr<db::Result> state =
      conn->Exec("SELECT state FROM jobs WHERE job_id = $1", {db::Param::Text(absl::StrCat(killed_job))});
  ASSERT_TRUE(state.ok());
  ASSERT_EQ(state->Get(0, 0), "running") << "the victim finished its job before it was killed";

  std::unique_ptr<eval::ServiceProcess> rescuer = start_worker("rescuer");
  ASSERT_NE(rescuer, nullptr);
  ASSERT_TRUE(WaitForMerges(*conn, std::chrono::seconds(120))) << rescuer->LogTail();
  EXPECT_TRUE(rescuer->Stop().ok());

  state = conn->Exec("SELECT state, attempts, lease_owner FROM jobs WHERE job_id = $1",
                     {db::Param::Text(absl::StrCat(killed_job))});
  ASSERT_TRUE(state.ok());
  EXPECT_EQ(state->Get(0, 0), "done");
  EXPECT_EQ(state->GetInt64(0, 1), 2) << "taken again after the lease ran out";
  EXPECT_EQ(state->Get(0, 2), "rescuer");
  EXPECT_EQ(testing::CountJobs(*conn, "kind = 'merge' AND state <> 'done'"), 0);
  EXPECT_EQ(testing::CountJobs(*conn, "kind = 'reconstruct'"), static_cast<int64_t>(tiles.size())) << "one per tile, none twice";
  const std::map<geo::TileKey, StoredPoses> recovered = AllPoses(*conn, tiles);
  for (const geo::TileKey& tile : tiles) {
    EXPECT_EQ(recovered.at(tile).merge_version, 1) << tile.ToString();
    ExpectSamePoses(undisturbed.at(tile).poses, recovered.at(tile).poses, tile.ToString());
  }
}

}  // namespace
}  // namespace semedge::merge
