// Recorded drives in the built-in town: files, determinism, validity, frontend accuracy,
// and the recording replayed into a real ingest service over loopback gRPC and PostGIS.

#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>

#include <gtest/gtest.h>

#include "absl/strings/str_cat.h"
#include "clients/vehicle_sim/app/recorder.h"
#include "clients/vehicle_sim/app/replay.h"
#include "clients/vehicle_sim/app/world_spec.h"
#include "common/db/test_database.h"
#include "common/submap/codec.h"
#include "common/submap/validate.h"
#include "common/util/logging.h"
#include "services/ingest/ingest_service.h"
#include "common/util/file.h"

namespace semedge::vehicle_sim {
namespace {

namespace fs = std::filesystem;

std::string ReadFile(const fs::path& path) { return util::ReadFileToString(path.string()).value_or(""); }

// One world and one recording shared by the tests (recording is the slow part).
class RecorderTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    spec_ = new WorldSpec();
    spec_->seed = 5;
    absl::StatusOr<World> world = BuildWorld(*spec_);
    ASSERT_TRUE(world.ok()) << world.status();
    world_ = new World(std::move(*world));
    root_ = new fs::path(fs::temp_directory_path() / absl::StrCat("semedge-recorder-", getpid()));
    fs::remove_all(*root_);
    summary_ = new absl::StatusOr<RecordSummary>(Recorder(Options()).Record(*spec_, *world_, (*root_ / "a").string()));
  }
  static void TearDownTestSuite() {
    fs::remove_all(*root_);
    delete summary_;
    delete root_;
    delete world_;
    delete spec_;
  }

  static Recorder::Options Options() {
    Recorder::Options options;
    options.sessions = 2;
    options.seed = 11;
    options.km_per_session = 1.0;
    options.submap_length_m = 200.0;
    options.fleet_size = 2;
    options.threads = 2;
    options.progress = false;
    return options;
  }

  static std::vector<fs::path> SubmapFiles(const fs::path& dir) {
    std::vector<fs::path> files;
    for (const auto& entry : fs::recursive_directory_iterator(dir / "submaps")) {
      if (entry.path().extension() == ".submap") files.push_back(entry.path());
    }
    std::sort(files.begin(), files.end());
    return files;
  }

  static WorldSpec* spec_;
  static World* world_;
  static fs::path* root_;
  static absl::StatusOr<RecordSummary>* summary_;
};

WorldSpec* RecorderTest::spec_ = nullptr;
World* RecorderTest::world_ = nullptr;
fs::path* RecorderTest::root_ = nullptr;
absl::StatusOr<RecordSummary>* RecorderTest::summary_ = nullptr;

TEST_F(RecorderTest, WritesSubmapsTruthAndManifest) {
  ASSERT_TRUE(summary_->ok()) << summary_->status();
  const RecordSummary& summary = **summary_;
  EXPECT_EQ(summary.sessions, 2);
  EXPECT_NEAR(summary.km, 2.0, 0.1);
  // A keyframe every 6 m of odometry (or 0.1 rad of turning), a tracked frame every 1.5 m.
  EXPECT_GT(summary.keyframes, 300);
  EXPECT_LT(summary.keyframes, 600);
  EXPECT_GT(summary.tracked_frames, 1000);
  const fs::path dir = *root_ / "a";
  const std::vector<fs::path> files = SubmapFiles(dir);
  EXPECT_EQ(static_cast<int>(files.size()), summary.submaps);
  EXPECT_GE(summary.submaps, 4);
  EXPECT_TRUE(fs::exists(dir / "manifest.json"));
  EXPECT_TRUE(fs::exists(dir / "truth" / "world.geojson"));

  int keyframes = 0;
  uint64_t bytes = 0;
  for (const fs::path& file : files) {
    const std::string blob = ReadFile(file);
    bytes += blob.size();
    absl::StatusOr<submap::Submap> submap = submap::DecodeCompressed(blob);
    ASSERT_TRUE(submap.ok()) << file << ": " << submap.status();
    EXPECT_TRUE(submap::Validate(*submap).ok()) << file;
    EXPECT_EQ(submap->vehicle_id, file.parent_path().filename().string());
    keyframes += static_cast<int>(submap->keyframes.size());
    int contours = 0;
    for (const submap::Keyframe& kf : submap->keyframes) {
      contours += static_cast<int>(kf.contours.size());
      ASSERT_TRUE(kf.gps.has_value());
    }
    EXPECT_GT(contours, static_cast<int>(submap->keyframes.size())) << "a road seen with few contours";
    EXPECT_GT(submap->landmarks.size(), 20u) << file;
  }
  EXPECT_EQ(keyframes, summary.keyframes);
  EXPECT_EQ(bytes, summary.bytes);

  // Truth: one row per keyframe per session plus a header.
  int truth_rows = 0;
  for (const auto& entry : fs::directory_iterator(dir / "truth")) {
    if (entry.path().extension() != ".csv") continue;
    std::ifstream csv(entry.path());
    std::string line;
    while (std::getline(csv, line)) ++truth_rows;
    --truth_rows;
  }
  EXPECT_EQ(truth_rows, summary.keyframes);
}

TEST_F(RecorderTest, FrontendIsLocallyAccurate) {
  ASSERT_TRUE(summary_->ok()) << summary_->status();
  const RecordSummary& summary = **summary_;
  SCOPED_TRACE(summary.BriefReport());
  // Dead reckoning alone is metres off after 100 m; the frontend keeps decimetres (what the
  // per-drive odometer calibration against a wandering GPS bias allows over 1 km drives:
  // scripts/bench.sh sim measures the 2 km case).
  EXPECT_GT(summary.num_100m_pairs, 50);
  EXPECT_LT(summary.mean_error_100m_m, 0.6);
  EXPECT_LT(summary.p95_error_100m_m, 1.0);
  EXPECT_LT(summary.max_odometry_scale_error, 0.01);
  // The error by axis: each component of an error is at most its length and the length at
  // most the sum of the components, so the means are bound alike.
  const double forward = summary.mean_forward_error_100m_m;
  const double lateral = summary.mean_lateral_error_100m_m;
  const double vertical = summary.mean_vertical_error_100m_m;
  for (double component : {forward, lateral, vertical}) {
    EXPECT_GT(component, 0.0);
    EXPECT_LE(component, summary.mean_error_100m_m + 1e-12);
  }
  EXPECT_LE(summary.mean_error_100m_m, forward + lateral + vertical + 1e-12);
}

// The odometer's scale from the markings' ground motion between keyframes, on every drive.
// The built-in town's hills (8 m over 150 m) bend the ground the registration takes as flat,
// so here it is no closer than GPS alone (about 0.15 %); on the Vaduz drives it is
// (scripts/bench.sh sim compares both).
TEST_F(RecorderTest, OdometerScaleComesFromTheGround) {
  ASSERT_TRUE(summary_->ok()) << summary_->status();
  const RecordSummary& summary = **summary_;
  SCOPED_TRACE(summary.BriefReport());
  EXPECT_EQ(summary.ground_scaled_sessions, summary.sessions);
  EXPECT_GT(summary.ground_scale_pairs, 50 * summary.sessions);
  EXPECT_LT(summary.max_odometry_scale_error, 0.004);
  // The bias all drives share is at most their mean error, and nonzero on noisy drives.
  EXPECT_LE(std::abs(summary.mean_signed_odometry_scale_error), summary.mean_odometry_scale_error + 1e-12);
  EXPECT_NE(summary.mean_signed_odometry_scale_error, 0.0);
}

// Bodies pitched by their load: the ground registration takes the road for the plane under
// the body, so its scale is only as good as the pitch the frontend holds. Estimated over
// each drive first, the pitch is found to a fraction of a mrad; held level, the scale goes
// off by about 0.75 % per mrad.
TEST_F(RecorderTest, FindsEachDrivesBodyPitchBeforeTheGroundScale) {
  ASSERT_TRUE(summary_->ok()) << summary_->status();
  Recorder::Options options = Options();
  options.drive.body_pitch_sigma_rad = 0.003;
  const absl::StatusOr<RecordSummary> pitched = Recorder(options).Record(*spec_, *world_, (*root_ / "pitched").string());
  options.estimate_body_pitch = false;
  const absl::StatusOr<RecordSummary> held = Recorder(options).Record(*spec_, *world_, (*root_ / "held").string());
  ASSERT_TRUE(pitched.ok()) << pitched.status();
  ASSERT_TRUE(held.ok()) << held.status();
  SCOPED_TRACE(absl::StrCat("estimated:\n", pitched->BriefReport(), "\nheld level:\n", held->BriefReport(),
                            "\nlevel:\n", (*summary_)->BriefReport()));
  EXPECT_LT(pitched->max_body_pitch_error_rad, 3e-4);
  EXPECT_LT((*summary_)->max_body_pitch_error_rad, 3e-4);
  EXPECT_EQ(held->max_body_pitch_error_rad, 0.0);  // not estimated: not reported
  EXPECT_LT(pitched->max_odometry_scale_error, 0.004);
  EXPECT_LT(pitched->mean_odometry_scale_error, 0.5 * held->mean_odometry_scale_error);
}

TEST_F(RecorderTest, SameSeedGivesTheSameBytes) {
  ASSERT_TRUE(summary_->ok());
  Recorder::Options options = Options();
  options.threads = 1;  // the schedule must not matter
  absl::StatusOr<RecordSummary> again = Recorder(options).Record(*spec_, *world_, (*root_ / "b").string());
  ASSERT_TRUE(again.ok()) << again.status();
  const std::vector<fs::path> a = SubmapFiles(*root_ / "a");
  const std::vector<fs::path> b = SubmapFiles(*root_ / "b");
  ASSERT_EQ(a.size(), b.size());
  for (size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(fs::relative(a[i], *root_ / "a"), fs::relative(b[i], *root_ / "b"));
    EXPECT_TRUE(ReadFile(a[i]) == ReadFile(b[i])) << a[i];
  }
  EXPECT_EQ(ReadFile(*root_ / "a" / "manifest.json"), ReadFile(*root_ / "b" / "manifest.json"));
}

// descriptor_bits = 128: the same drives, each descriptor cut to its first 16 bytes, 16
// bytes a landmark fewer; anything else is refused by the option's name.
TEST_F(RecorderTest, UploadsTheFirstDescriptorBits) {
  ASSERT_TRUE(summary_->ok());
  Recorder::Options options = Options();
  options.descriptor_bits = 128;
  absl::StatusOr<RecordSummary> cut = Recorder(options).Record(*spec_, *world_, (*root_ / "c").string());
  ASSERT_TRUE(cut.ok()) << cut.status();
  const std::vector<fs::path> a = SubmapFiles(*root_ / "a");
  const std::vector<fs::path> c = SubmapFiles(*root_ / "c");
  ASSERT_EQ(a.size(), c.size());
  size_t landmarks = 0;
  size_t bytes_a = 0;
  size_t bytes_c = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    const std::string blob_a = ReadFile(a[i]);
    const std::string blob_c = ReadFile(c[i]);
    bytes_a += blob_a.size();
    bytes_c += blob_c.size();
    absl::StatusOr<submap::Submap> full = submap::DecodeCompressed(blob_a);
    absl::StatusOr<submap::Submap> half = submap::DecodeCompressed(blob_c);
    ASSERT_TRUE(full.ok() && half.ok()) << c[i];
    EXPECT_EQ(full->descriptor_bits, 256);
    EXPECT_EQ(half->descriptor_bits, 128);
    ASSERT_EQ(full->landmarks.size(), half->landmarks.size()) << c[i];
    for (size_t j = 0; j < full->landmarks.size(); ++j) {
      submap::Descriptor expected = full->landmarks[j].descriptor;
      std::fill(expected.begin() + 16, expected.end(), uint8_t{0});
      EXPECT_EQ(half->landmarks[j].descriptor, expected) << c[i] << " landmark " << j;
    }
    landmarks += full->landmarks.size();
  }
  ASSERT_GT(landmarks, 100u);
  EXPECT_GT(bytes_a, bytes_c + 15 * landmarks);
  EXPECT_LE(bytes_a, bytes_c + 17 * landmarks);

  options.descriptor_bits = 100;
  EXPECT_EQ(options.Validate().message(), "descriptor_bits: 100, need a multiple of 64 from 64 to 256");
}

// Contours go up only to contour_range_m; the frontend registers the ground over those to
// ground_contour_range_m all the same, so uploading to the farther range changes the
// contours alone: the same odometer calibration, poses and landmarks.
TEST_F(RecorderTest, UploadsContoursToTheirRangeAndRegistersTheGroundFarther) {
  ASSERT_TRUE(summary_->ok());
  Recorder::Options options = Options();
  ASSERT_LT(options.contour_range_m, options.ground_contour_range_m);
  options.contour_range_m = options.ground_contour_range_m;
  absl::StatusOr<RecordSummary> farther = Recorder(options).Record(*spec_, *world_, (*root_ / "d").string());
  ASSERT_TRUE(farther.ok()) << farther.status();
  EXPECT_EQ(farther->ground_scale_pairs, (*summary_)->ground_scale_pairs);
  EXPECT_EQ(farther->max_odometry_scale_error, (*summary_)->max_odometry_scale_error);
  EXPECT_EQ(farther->mean_error_100m_m, (*summary_)->mean_error_100m_m);
  EXPECT_GT(farther->bytes_contours, (*summary_)->bytes_contours * 21 / 20);

  const double near_v = FlatGroundRow(Recorder::DefaultCalibration(), Options().contour_range_m) + 0.5;
  const std::vector<fs::path> a = SubmapFiles(*root_ / "a");
  const std::vector<fs::path> d = SubmapFiles(*root_ / "d");
  ASSERT_EQ(a.size(), d.size());
  int points_beyond = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    absl::StatusOr<submap::Submap> near = submap::DecodeCompressed(ReadFile(a[i]));
    absl::StatusOr<submap::Submap> far = submap::DecodeCompressed(ReadFile(d[i]));
    ASSERT_TRUE(near.ok() && far.ok()) << a[i];
    ASSERT_EQ(near->keyframes.size(), far->keyframes.size());
    EXPECT_EQ(near->landmarks.size(), far->landmarks.size());
    for (size_t k = 0; k < near->keyframes.size(); ++k) {
      EXPECT_EQ(near->keyframes[k].anchor_from_vehicle.translation, far->keyframes[k].anchor_from_vehicle.translation);
      for (const submap::Contour& c : near->keyframes[k].contours) {
        for (const Eigen::Vector2d& p : c.points_px) EXPECT_GE(p.y(), near_v) << a[i] << " keyframe " << k;
      }
      for (const submap::Contour& c : far->keyframes[k].contours) {
        for (const Eigen::Vector2d& p : c.points_px) points_beyond += p.y() < near_v ? 1 : 0;
      }
    }
  }
  EXPECT_GT(points_beyond, 1000);
}

TEST_F(RecorderTest, ReplayStoresEverySubmap) {
  ASSERT_TRUE(summary_->ok());
  using db::testing::TestDatabase;
  ASSERT_TRUE(TestDatabase::Get().Reset().ok());
  constexpr char kSecret[] = "recorder-test-secret-0123";
  const auth::TokenAuthority authority(kSecret);
  db::ConnectionPool pool(TestDatabase::Get().conninfo(), 4);
  ingest::IngestCore core(ingest::IngestCore::Options(), &pool, util::NullLogger());
  ingest::IngestServer::Options server_options;
  server_options.listen_address = "127.0.0.1:0";
  auto server = ingest::IngestServer::Start(server_options, &core, &pool, &authority, util::NullLogger());
  ASSERT_TRUE(server.ok()) << server.status();

  absl::StatusOr<std::vector<RecordedSubmap>> submaps = ListRecordedSubmaps((*root_ / "a").string());
  ASSERT_TRUE(submaps.ok()) << submaps.status();
  FleetReplayer::Options options;
  options.target = absl::StrCat("127.0.0.1:", (*server)->port());
  options.vehicles = 2;
  options.token_secret = kSecret;
  options.progress = false;
  absl::StatusOr<ReplaySummary> replay = FleetReplayer(options).Replay(*submaps);
  (*server)->Shutdown();
  ASSERT_TRUE(replay.ok()) << replay.status();
  EXPECT_EQ(replay->uploaded, (*summary_)->submaps) << replay->BriefReport();
  EXPECT_EQ(replay->rejected, 0) << replay->BriefReport();
  EXPECT_NEAR(replay->km, (*summary_)->km, 0.1);

  auto conn = TestDatabase::Get().Connect();
  ASSERT_TRUE(conn.ok());
  auto count = conn->Exec("SELECT count(*), count(DISTINCT vehicle_id) FROM submaps");
  ASSERT_TRUE(count.ok()) << count.status();
  EXPECT_EQ(count->GetInt64(0, 0), (*summary_)->submaps);
  EXPECT_EQ(count->GetInt64(0, 1), 2);
  auto jobs = conn->Exec("SELECT count(*) FROM jobs WHERE kind = 'merge'");
  ASSERT_TRUE(jobs.ok()) << jobs.status();
  EXPECT_GT(jobs->GetInt64(0, 0), 0);
}

}  // namespace
}  // namespace semedge::vehicle_sim
