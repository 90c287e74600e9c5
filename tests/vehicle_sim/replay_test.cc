// A recorded fleet replayed into a real ingest service over loopback gRPC and PostGIS.

#include <filesystem>
#include <fstream>

#include <gtest/gtest.h>

#include "absl/strings/str_cat.h"
#include "clients/vehicle_sim/app/replay.h"
#include "common/db/test_database.h"
#include "common/submap/codec.h"
#include "common/submap/random_submap.h"
#include "common/util/logging.h"
#include "services/ingest/ingest_service.h"

namespace semedge::vehicle_sim {
namespace {

namespace fs = std::filesystem;
using db::testing::TestDatabase;

constexpr char kSecret[] = "replay-test-secret-0123";

class ReplayTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_TRUE(TestDatabase::Get().Reset().ok());
    dir_ = fs::temp_directory_path() / absl::StrCat("semedge-replay-", getpid());
    fs::remove_all(dir_);
    core_ = std::make_unique<ingest::IngestCore>(ingest::IngestCore::Options(), &pool_, util::NullLogger());
    ingest::IngestServer::Options options;
    options.listen_address = "127.0.0.1:0";
    auto server = ingest::IngestServer::Start(options, core_.get(), &pool_, &authority_, util::NullLogger());
    ASSERT_TRUE(server.ok()) << server.status();
    server_ = std::move(*server);
  }
  void TearDown() override {
    server_->Shutdown();
    fs::remove_all(dir_);
  }

  // A recording of `vehicles` vehicles with `per_vehicle` submaps each.
  int WriteRecording(int vehicles, int per_vehicle) {
    for (int v = 0; v < vehicles; ++v) {
      const std::string vehicle = absl::StrCat("sim-1-", v);
      fs::create_directories(dir_ / "submaps" / vehicle);
      for (int i = 0; i < per_vehicle; ++i) {
        submap::RandomSubmapOptions options;
        options.seed = 100 * v + i;
        options.vehicle_id = vehicle;
        options.session_id = absl::StrCat("s1-", v);
        options.sequence = static_cast<uint32_t>(i);
        options.length_m = 120.0;
        const std::string blob = *submap::EncodeCompressed(submap::RandomSubmap(options));
        std::ofstream(dir_ / "submaps" / vehicle / absl::StrCat(options.session_id, "-", i, ".submap"),
                      std::ios::binary)
            << blob;
      }
    }
    return vehicles * per_vehicle;
  }

  FleetReplayer::Options ReplayOptions(int vehicles) const {
    FleetReplayer::Options options;
    options.target = absl::StrCat("127.0.0.1:", server_->port());
    options.vehicles = vehicles;
    options.token_secret = kSecret;
    options.progress = false;
    return options;
  }

  int64_t Count(const std::string& sql) {
    auto conn = TestDatabase::Get().Connect();
    auto result = conn->Exec(sql);
    return result.ok() ? result->GetInt64(0, 0) : -1;
  }

  const auth::TokenAuthority authority_{kSecret};
  db::ConnectionPool pool_{TestDatabase::Get().conninfo(), 8};
  std::unique_ptr<ingest::IngestCore> core_;
  std::unique_ptr<ingest::IngestServer> server_;
  fs::path dir_;
};

TEST_F(ReplayTest, EverySubmapOfTheFleetIsStoredOnce) {
  const int total = WriteRecording(6, 4);
  absl::StatusOr<std::vector<RecordedSubmap>> submaps = ListRecordedSubmaps(dir_.string());
  ASSERT_TRUE(submaps.ok()) << submaps.status();
  ASSERT_EQ(submaps->size(), static_cast<size_t>(total));

  absl::StatusOr<ReplaySummary> summary = FleetReplayer(ReplayOptions(4)).Replay(*submaps);
  ASSERT_TRUE(summary.ok()) << summary.status();
  EXPECT_EQ(summary->uploaded, total) << summary->BriefReport();
  EXPECT_EQ(summary->rejected, 0);
  EXPECT_NEAR(summary->km, total * 0.12, 0.05);
  EXPECT_GT(summary->bytes_per_km(), 0.0);
  EXPECT_EQ(Count("SELECT count(*) FROM submaps"), total);
  EXPECT_EQ(Count("SELECT count(DISTINCT vehicle_id) FROM submaps"), 6);

  // Replaying again changes nothing: every upload is a duplicate.
  absl::StatusOr<ReplaySummary> again = FleetReplayer(ReplayOptions(2)).Replay(*submaps);
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(again->duplicates, total);
  EXPECT_EQ(Count("SELECT count(*) FROM submaps"), total);
}

TEST_F(ReplayTest, ShardsShareTheFleetWithoutOverlap) {
  const int total = WriteRecording(5, 2);
  absl::StatusOr<std::vector<RecordedSubmap>> submaps = ListRecordedSubmaps(dir_.string());
  ASSERT_TRUE(submaps.ok());
  int uploaded = 0;
  for (int shard = 0; shard < 3; ++shard) {
    FleetReplayer::Options options = ReplayOptions(2);
    options.shard_index = shard;
    options.shard_count = 3;
    absl::StatusOr<ReplaySummary> summary = FleetReplayer(options).Replay(*submaps);
    ASSERT_TRUE(summary.ok()) << summary.status();
    // Vehicles 0 and 3, 1 and 4, then 2: two submaps each.
    EXPECT_EQ(summary->submaps, shard < 2 ? 4 : 2) << shard;
    EXPECT_EQ(summary->duplicates, 0) << shard;
    uploaded += summary->uploaded;
  }
  EXPECT_EQ(uploaded, total);
  EXPECT_EQ(Count("SELECT count(*) FROM submaps"), total);

  FleetReplayer::Options bad = ReplayOptions(1);
  bad.shard_index = 3;
  bad.shard_count = 3;
  EXPECT_EQ(FleetReplayer(bad).Replay(*submaps).status().code(), absl::StatusCode::kInvalidArgument);
}

TEST_F(ReplayTest, ReportsRejectionsWithTheirCode) {
  WriteRecording(1, 2);
  absl::StatusOr<std::vector<RecordedSubmap>> submaps = ListRecordedSubmaps(dir_.string());
  ASSERT_TRUE(submaps.ok());
  FleetReplayer::Options options = ReplayOptions(1);
  options.token_secret = "a-different-secret-01234";
  options.upload.retry.max_attempts = 1;
  absl::StatusOr<ReplaySummary> summary = FleetReplayer(options).Replay(*submaps);
  ASSERT_TRUE(summary.ok());
  EXPECT_EQ(summary->rejected, 2);
  EXPECT_EQ(summary->rejections.count("UNAUTHENTICATED"), 1u) << summary->BriefReport();
  EXPECT_EQ(Count("SELECT count(*) FROM submaps"), 0);
}

TEST(ListRecordedSubmaps, SaysWhatIsMissing) {
  EXPECT_EQ(ListRecordedSubmaps("/nonexistent").status().code(), absl::StatusCode::kNotFound);
}

}  // namespace
}  // namespace semedge::vehicle_sim
