// The reconstruct worker against a real PostGIS: publishing a tile's edges, the pipeline of
// merge and reconstruct workers on ingested drives, and a worker killed in the middle of a
// job.

#include "services/reconstruct/tile_reconstructor.h"

#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <thread>

#include <gtest/gtest.h>

#include "absl/strings/str_cat.h"
#include "clients/vehicle_sim/app/world_spec.h"
#include "common/db/test_database.h"
#include "common/submap/semantic_class.h"
#include "common/jobs/job_queue.h"
#include "common/jobs/worker.h"
#include "common/util/logging.h"
#include "services/merge/merge_test_util.h"
#include "services/merge/tile_merger.h"
#include "services/merge/tile_store.h"
#include "services/merge/worker_test_util.h"
#include "services/reconstruct/reconstruct_sim_util.h"
#include "services/reconstruct/tile_publisher.h"
#include "tools/eval/metrics/edge_accuracy.h"

namespace semedge::reconstruct {
namespace {

namespace fs = std::filesystem;
using db::testing::TestDatabase;
namespace mt = merge::testing;

PublishedEdge Line(v1::SemanticClass semantic_class, double lon0, double lat0, double lon1, double lat1, bool closed) {
  PublishedEdge edge;
  edge.semantic_class = semantic_class;
  edge.type = closed ? "dash" : "boundary";
  edge.closed = closed;
  edge.points = {{lat0, lon0, 450.25}, {lat1, lon1, 450.5}};
  if (closed) edge.points.push_back({lat1 + 1e-5, lon1, 450.75});
  edge.observation_count = 7;
  edge.session_count = 2;
  edge.residual_px = 0.4;
  edge.confidence = 0.8;
  edge.mean_height_m = 450.5;
  return edge;
}

class TilePublisherTest : public ::testing::Test {
 protected:
  void SetUp() override { ASSERT_TRUE(TestDatabase::Get().Reset().ok()); }
};

TEST_F(TilePublisherTest, PublishesVersionsAtomicallyAndNotifies) {
  absl::StatusOr<db::Connection> conn = TestDatabase::Get().Connect();
  absl::StatusOr<db::Connection> listener = TestDatabase::Get().Connect();
  ASSERT_TRUE(conn.ok() && listener.ok());
  ASSERT_TRUE(listener->ExecScript(absl::StrCat("LISTEN ", kPublishChannel)).ok());
  const geo::TileKey tile = geo::TileContaining(9.52, 47.14, geo::kProcessingZoom);
  ASSERT_TRUE(conn->Exec("INSERT INTO tiles (z, x, y, bounds) VALUES ($1, $2, $3, ST_Transform(ST_TileEnvelope($1, $2, $3), 4326))",
                         {db::Param::Text(absl::StrCat(tile.z)), db::Param::Text(absl::StrCat(tile.x)),
                          db::Param::Text(absl::StrCat(tile.y))})
                  .ok());
  const std::vector<PublishedEdge> first = {Line(v1::SEMANTIC_CLASS_LANE_MARKING, 9.5201, 47.1401, 9.5202, 47.1402, true),
                                            Line(v1::SEMANTIC_CLASS_DRIVABLE_AREA, 9.5203, 47.1403, 9.5204, 47.1404, false)};
  absl::StatusOr<int64_t> v1 = PublishTileEdges(*conn, tile, first);
  ASSERT_TRUE(v1.ok()) << v1.status();
  EXPECT_EQ(*v1, 1);
  absl::StatusOr<std::vector<std::pair<std::string, std::string>>> notes =
      listener->WaitForNotifications(std::chrono::seconds(2));
  ASSERT_TRUE(notes.ok());
  ASSERT_EQ(notes->size(), 1u);
  EXPECT_EQ((*notes)[0].second, absl::StrCat(tile.ToString(), "/1"));

  absl::StatusOr<std::vector<PublishedEdge>> loaded = LoadPublishedEdges(*conn);
  ASSERT_TRUE(loaded.ok()) << loaded.status();
  ASSERT_EQ(loaded->size(), 2u);
  for (size_t i = 0; i < 2; ++i) {
    const PublishedEdge& a = first[i];
    const PublishedEdge& b = (*loaded)[i];
    EXPECT_EQ(b.semantic_class, a.semantic_class);
    EXPECT_EQ(b.type, a.type);
    EXPECT_EQ(b.closed, a.closed);
    ASSERT_EQ(b.points.size(), a.points.size()) << "a closed outline comes back without the repeated point";
    for (size_t p = 0; p < a.points.size(); ++p) {
      EXPECT_NEAR(b.points[p].longitude_deg, a.points[p].longitude_deg, 1e-9);
      EXPECT_NEAR(b.points[p].latitude_deg, a.points[p].latitude_deg, 1e-9);
      EXPECT_NEAR(b.points[p].altitude_m, a.points[p].altitude_m, 1e-4);
    }
    EXPECT_EQ(b.observation_count, 7);
    EXPECT_EQ(b.session_count, 2);
    EXPECT_EQ(b.tile_version, 1);
  }

  // A second version replaces the first entirely.
  absl::StatusOr<int64_t> v2 = PublishTileEdges(*conn, tile, {first[1]});
  ASSERT_TRUE(v2.ok());
  EXPECT_EQ(*v2, 2);
  loaded = LoadPublishedEdges(*conn);
  ASSERT_TRUE(loaded.ok());
  ASSERT_EQ(loaded->size(), 1u);
  EXPECT_EQ((*loaded)[0].tile_version, 2);
  absl::StatusOr<db::Result> rows = conn->Exec("SELECT count(*) FROM edges");
  ASSERT_TRUE(rows.ok());
  EXPECT_EQ(rows->GetInt64(0, 0), 1) << "older versions are deleted";

  // A bad edge: INVALID_ARGUMENT naming it, nothing published (inside the caller's
  // transaction, which rolls back).
  std::vector<PublishedEdge> bad = first;
  bad[1].points[1].latitude_deg = std::nan("");
  absl::Status refused = db::InTransaction(*conn, [&]() { return PublishTileEdges(*conn, tile, bad).status(); });
  EXPECT_EQ(refused.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(refused.message().find("edges[1].points[1]"), std::string::npos) << refused;
  bad = {first[0]};
  bad[0].points.resize(1);
  refused = PublishTileEdges(*conn, tile, bad).status();
  EXPECT_NE(refused.message().find("edges[0].points: 1 points"), std::string::npos) << refused;
  loaded = LoadPublishedEdges(*conn);
  ASSERT_TRUE(loaded.ok());
  ASSERT_EQ(loaded->size(), 1u);
  EXPECT_EQ((*loaded)[0].tile_version, 2);
}

// Drives of the built-in town, recorded once for the suite.
class TileReconstructorTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    absl::StatusOr<vehicle_sim::World> world = vehicle_sim::BuildWorld(vehicle_sim::WorldSpec{});
    ASSERT_TRUE(world.ok()) << world.status();
    world_ = new vehicle_sim::World(std::move(*world));
    root_ = new fs::path(fs::temp_directory_path() / absl::StrCat("semedge-reconstruct-worker-", getpid()));
    for (uint64_t seed : {28, 266}) {
      absl::StatusOr<mt::Recording> recorded =
          mt::RecordSessions(*world_, seed, 2, 0.6, (*root_ / absl::StrCat("seed", seed)).string());
      ASSERT_TRUE(recorded.ok()) << recorded.status();
    }
    recorded_ = true;
  }

  static void TearDownTestSuite() {
    if (root_ != nullptr) fs::remove_all(*root_);
    delete root_;
    delete world_;
  }

  void SetUp() override {
    ASSERT_TRUE(recorded_) << "no recording";
    ASSERT_TRUE(TestDatabase::Get().Reset().ok());
  }

  // Ingests the drives and merges every tile with an in-process worker.
  static std::set<geo::TileKey> IngestAndMerge(db::ConnectionPool* pool) {
    absl::StatusOr<std::set<geo::TileKey>> tiles = mt::IngestRecordedSubmaps(pool, root_->string());
    EXPECT_TRUE(tiles.ok()) << tiles.status();
    jobs::JobQueue queue(jobs::JobQueue::Options(), pool);
    merge::TileMerger merger(merge::TileMerger::Options(), pool, util::NullLogger());
    jobs::Worker::Options options;
    options.kind = jobs::JobKind::kMerge;
    options.worker_id = "merge-test";
    options.poll_interval = std::chrono::milliseconds(100);
    jobs::Worker worker(options, &queue,
                        [&](const jobs::Job& job, const jobs::JobControl& control) { return merger.Run(job, control); },
                        util::NullLogger());
    EXPECT_TRUE(worker.Start().ok());
    absl::StatusOr<db::Connection> conn = TestDatabase::Get().Connect();
    EXPECT_TRUE(conn.ok() && mt::WaitForJobs(*conn, "merge", std::chrono::seconds(120)));
    worker.Stop(jobs::Worker::StopMode::kFinish);
    return tiles.ok() ? *tiles : std::set<geo::TileKey>();
  }

  // The tile's edges as the core computes them in memory from its stored submaps and poses.
  static absl::StatusOr<std::vector<PublishedEdge>> ReconstructStoredTile(db::Connection& conn,
                                                                         const ReconstructCore& core,
                                                                         const geo::TileKey& tile) {
    absl::StatusOr<merge::TileSubmaps> inputs = merge::LoadTileSubmaps(conn, tile, 40.0);
    if (!inputs.ok()) return inputs.status();
    absl::StatusOr<merge::StoredPoses> poses = merge::LoadAlignedPoses(conn, tile);
    if (!poses.ok()) return poses.status();
    std::vector<const submap::Submap*> submaps;
    for (const submap::Submap& s : inputs->submaps) submaps.push_back(&s);
    return ReconstructTileInputs(core, tile, submaps, poses->poses, nullptr);
  }

  static std::string ProgramPath() { return std::string(SEMEDGE_BIN_DIR) + "/semedge-reconstruct"; }

  static std::unique_ptr<eval::ServiceProcess> StartWorker(const std::string& name, int lease_s) {
    fs::create_directories(*root_ / "logs");
    absl::StatusOr<std::unique_ptr<eval::ServiceProcess>> process = eval::ServiceProcess::Start(
        name, ProgramPath(),
        {"--db_url=" + TestDatabase::Get().conninfo(), "--worker_id=" + name, absl::StrCat("--lease_s=", lease_s),
         "--poll_ms=100", "--log_level=warn"},
        (*root_ / "logs" / (name + ".log")).string());
    EXPECT_TRUE(process.ok()) << process.status();
    return process.ok() ? std::move(*process) : nullptr;
  }

  static vehicle_sim::World* world_;
  static fs::path* root_;
  static bool recorded_;
};

vehicle_sim::World* TileReconstructorTest::world_ = nullptr;
fs::path* TileReconstructorTest::root_ = nullptr;
bool TileReconstructorTest::recorded_ = false;

// Ingest, merge and reconstruct workers end to end: every tile gets a published version,
// the map is what the core computes from the stored inputs, and it lies on the ground truth.
TEST_F(TileReconstructorTest, PublishesEveryMergedTile) {
  db::ConnectionPool pool(TestDatabase::Get().conninfo(), 4);
  const std::set<geo::TileKey> tiles = IngestAndMerge(&pool);
  ASSERT_FALSE(tiles.empty());
  absl::StatusOr<db::Connection> conn = TestDatabase::Get().Connect();
  ASSERT_TRUE(conn.ok());
  EXPECT_EQ(mt::CountJobs(*conn, "kind = 'reconstruct' AND state = 'pending'"), static_cast<int64_t>(tiles.size()));

  std::unique_ptr<eval::ServiceProcess> worker = StartWorker("reconstruct-a", 30);
  ASSERT_NE(worker, nullptr);
  ASSERT_TRUE(mt::WaitForJobs(*conn, "reconstruct", std::chrono::seconds(180))) << worker->LogTail();
  EXPECT_TRUE(worker->Stop().ok());
  EXPECT_EQ(mt::CountJobs(*conn, "kind = 'reconstruct' AND state = 'done'"), static_cast<int64_t>(tiles.size()));
  absl::StatusOr<db::Result> versions = conn->Exec("SELECT count(*) FROM tiles WHERE version = 1");
  ASSERT_TRUE(versions.ok());
  EXPECT_EQ(versions->GetInt64(0, 0), static_cast<int64_t>(tiles.size()));

  absl::StatusOr<std::vector<PublishedEdge>> published = LoadPublishedEdges(*conn);
  ASSERT_TRUE(published.ok()) << published.status();
  ASSERT_GT(published->size(), 20u);

  // The same edges as the core computes in memory from the stored inputs.
  const ReconstructCore core(ReconstructCore::Options{});
  size_t expected_count = 0;
  for (const geo::TileKey& tile : tiles) {
    absl::StatusOr<std::vector<PublishedEdge>> edges = ReconstructStoredTile(*conn, core, tile);
    ASSERT_TRUE(edges.ok()) << edges.status();
    expected_count += edges->size();
  }
  EXPECT_EQ(published->size(), expected_count);

  // Against the ground truth, in one frame: the edges of every tile near the truth.
  const geo::TileKey first = *tiles.begin();
  const merge::TileFrame frame = merge::TileFrame::ForTile(first);
  std::vector<eval::Edge> reconstructed;
  for (const PublishedEdge& edge : *published) {
    eval::Edge e;
    e.edge_class = std::string(submap::SemanticClassName(edge.semantic_class));
    e.closed = edge.closed;
    for (const geo::Wgs84& p : edge.points) e.points.push_back(frame.ToTile(p));
    reconstructed.push_back(std::move(e));
  }
  const testing::GroundTruthInTile truth = testing::GroundTruth(*world_, frame);
  std::map<merge::KeyframeId, geo::Rigid3d> seen_from;
  for (const geo::TileKey& tile : tiles) {
    absl::StatusOr<merge::StoredPoses> poses = merge::LoadAlignedPoses(*conn, tile);
    ASSERT_TRUE(poses.ok());
    for (const auto& [id, pose] : poses->poses) seen_from[id] = frame.FromGlobal(pose);
  }
  absl::StatusOr<eval::Coverage> seen = testing::SeenCoverage(seen_from);
  ASSERT_TRUE(seen.ok());
  absl::StatusOr<eval::EdgeAccuracy> accuracy =
      eval::EvaluateEdges(truth.edges, reconstructed, *seen, eval::EdgeEvalOptions());
  ASSERT_TRUE(accuracy.ok()) << accuracy.status();
  std::cout << accuracy->BriefReport();
  // Absolute: the merged poses carry the sessions' remaining GPS error (decimetres), so
  // the 0.5 m threshold is the one to hold here.
  EXPECT_GT(accuracy->all().f1.back(), 0.5);
}

// A worker reconstructs many tiles one after the other: each tile's edges must not depend on
// which tiles the process reconstructed before (a retried job lands on a worker with another
// past), to the last bit of every figure.
TEST_F(TileReconstructorTest, ATilesEdgesDoNotDependOnWhatTheProcessReconstructedBefore) {
  db::ConnectionPool pool(TestDatabase::Get().conninfo(), 4);
  const std::set<geo::TileKey> tiles = IngestAndMerge(&pool);
  ASSERT_GE(tiles.size(), 2u);
  absl::StatusOr<db::Connection> conn = TestDatabase::Get().Connect();
  ASSERT_TRUE(conn.ok());
  const ReconstructCore core(ReconstructCore::Options{});
  auto reconstruct = [&](const geo::TileKey& tile) {
    absl::StatusOr<std::vector<PublishedEdge>> edges = ReconstructStoredTile(*conn, core, tile);
    EXPECT_TRUE(edges.ok()) << edges.status();
    return edges.ok() ? *std::move(edges) : std::vector<PublishedEdge>();
  };
  std::map<geo::TileKey, std::vector<PublishedEdge>> forward;
  for (const geo::TileKey& tile : tiles) forward[tile] = reconstruct(tile);
  for (auto it = tiles.rbegin(); it != tiles.rend(); ++it) {
    const std::vector<PublishedEdge> again = reconstruct(*it);
    const std::vector<PublishedEdge>& first = forward[*it];
    ASSERT_EQ(again.size(), first.size()) << it->ToString();
    for (size_t e = 0; e < first.size(); ++e) {
      EXPECT_EQ(again[e].residual_px, first[e].residual_px) << it->ToString() << " edge " << e;
      EXPECT_EQ(again[e].confidence, first[e].confidence) << it->ToString() << " edge " << e;
      EXPECT_EQ(again[e].observation_count, first[e].observation_count) << it->ToString() << " edge " << e;
      ASSERT_EQ(again[e].points.size(), first[e].points.size()) << it->ToString() << " edge " << e;
      for (size_t i = 0; i < first[e].points.size(); ++i) {
        EXPECT_EQ(again[e].points[i].longitude_deg, first[e].points[i].longitude_deg) << it->ToString() << " edge " << e;
        EXPECT_EQ(again[e].points[i].latitude_deg, first[e].points[i].latitude_deg) << it->ToString() << " edge " << e;
      }
    }
  }
}

// A reconstruct worker killed in the middle of a job: another finishes it once the lease
// runs out, and the published map equals an undisturbed run's.
TEST_F(TileReconstructorTest, AKilledWorkersJobIsFinishedByAnotherWithTheSameMap) {
  std::vector<PublishedEdge> undisturbed;
  std::set<geo::TileKey> tiles;
  {
    db::ConnectionPool pool(TestDatabase::Get().conninfo(), 4);
    tiles = IngestAndMerge(&pool);
    std::unique_ptr<eval::ServiceProcess> worker = StartWorker("calm", 2);
    ASSERT_NE(worker, nullptr);
    absl::StatusOr<db::Connection> conn = TestDatabase::Get().Connect();
    ASSERT_TRUE(conn.ok());
    ASSERT_TRUE(mt::WaitForJobs(*conn, "reconstruct", std::chrono::seconds(180))) << worker->LogTail();
    EXPECT_TRUE(worker->Stop().ok());
    absl::StatusOr<std::vector<PublishedEdge>> edges = LoadPublishedEdges(*conn);
    ASSERT_TRUE(edges.ok());
    undisturbed = std::move(*edges);
  }

  ASSERT_TRUE(TestDatabase::Get().Reset().ok());
  db::ConnectionPool pool(TestDatabase::Get().conninfo(), 4);
  ASSERT_EQ(IngestAndMerge(&pool), tiles);
  absl::StatusOr<db::Connection> conn = TestDatabase::Get().Connect();
  ASSERT_TRUE(conn.ok());
  std::unique_ptr<eval::ServiceProcess> victim = StartWorker("victim", 2);
  ASSERT_NE(victim, nullptr);
  absl::StatusOr<int64_t> killed =
      mt::KillWhileHoldingJob(*conn, "reconstruct", "victim", victim.get(), std::chrono::seconds(60));
  ASSERT_TRUE(killed.ok()) << killed.status();
  absl::StatusOr<db::Result> state =
      conn->Exec("SELECT state FROM jobs WHERE job_id = $1", {db::Param::Text(absl::StrCat(*killed))});
  ASSERT_TRUE(state.ok());
  ASSERT_EQ(state->Get(0, 0), "running") << "the victim finished its job before it was killed";

  std::unique_ptr<eval::ServiceProcess> rescuer = StartWorker("rescuer", 2);
  ASSERT_NE(rescuer, nullptr);
  ASSERT_TRUE(mt::WaitForJobs(*conn, "reconstruct", std::chrono::seconds(180))) << rescuer->LogTail();
  EXPECT_TRUE(rescuer->Stop().ok());
  state = conn->Exec("SELECT state, attempts, lease_owner FROM jobs WHERE job_id = $1",
                     {db::Param::Text(absl::StrCat(*killed))});
  ASSERT_TRUE(state.ok());
  EXPECT_EQ(state->Get(0, 0), "done");
  EXPECT_EQ(state->GetInt64(0, 1), 2);
  EXPECT_EQ(state->Get(0, 2), "rescuer");
  absl::StatusOr<db::Result> versions = conn->Exec("SELECT count(*) FROM tiles WHERE version = 1");
  ASSERT_TRUE(versions.ok());
  EXPECT_EQ(versions->GetInt64(0, 0), static_cast<int64_t>(tiles.size())) << "each tile published once";

  absl::StatusOr<std::vector<PublishedEdge>> recovered = LoadPublishedEdges(*conn);
  ASSERT_TRUE(recovered.ok());
  ASSERT_EQ(recovered->size(), undisturbed.size());
  for (size_t i = 0; i < undisturbed.size(); ++i) {
    const PublishedEdge& a = undisturbed[i];
    const PublishedEdge& b = (*recovered)[i];
    EXPECT_EQ(a.tile, b.tile);
    EXPECT_EQ(a.semantic_class, b.semantic_class);
    EXPECT_EQ(a.type, b.type);
    ASSERT_EQ(a.points.size(), b.points.size()) << i;
    for (size_t p = 0; p < a.points.size(); ++p) {
      EXPECT_EQ(a.points[p].longitude_deg, b.points[p].longitude_deg);
      EXPECT_EQ(a.points[p].latitude_deg, b.points[p].latitude_deg);
      EXPECT_EQ(a.points[p].altitude_m, b.points[p].altitude_m);
    }
  }
}

}  // namespace
}  // namespace semedge::reconstruct
