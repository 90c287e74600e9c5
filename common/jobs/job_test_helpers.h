#pragma once

// Shared by the tests of common/jobs: a fresh test database with tiles and jobs in it.

#include <cstdint>
#include <string>

#include <gtest/gtest.h>

#include "absl/strings/str_cat.h"
#include "common/db/connection.h"
#include "common/db/test_database.h"
#include "common/geo/tile_math.h"
#include "common/jobs/job_queue.h"

namespace semedge::jobs::testing {

inline geo::TileKey TestTile(int i) { return geo::TileKey{16, 34000 + i, 23000}; }

class JobsTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_TRUE(db::testing::TestDatabase::Get().Reset().ok());
    absl::StatusOr<db::Connection> conn = db::testing::TestDatabase::Get().Connect();
    ASSERT_TRUE(conn.ok()) << conn.status();
    conn_.emplace(std::move(*conn));
  }

  void TearDown() override {
    if (conn_) RemoveInjectedFailure();
  }

  // The next update of a jobs row, in any transaction, fails with a serialization failure
  // (SQLSTATE 40001, which a JobQueue call tries again); later ones run. Removed at TearDown.
  void FailTheNextJobUpdate() {
    Sql("CREATE SEQUENCE job_update_failures");
    Sql("CREATE FUNCTION fail_next_job_update() RETURNS trigger LANGUAGE plpgsql AS $$ BEGIN "
        "IF nextval('job_update_failures') = 1 THEN "
        "RAISE EXCEPTION 'injected failure' USING ERRCODE = 'serialization_failure'; END IF; "
        "RETURN NEW; END $$");
    Sql("CREATE TRIGGER fail_next_job_update BEFORE UPDATE ON jobs FOR EACH ROW "
        "EXECUTE FUNCTION fail_next_job_update()");
  }
  void RemoveInjectedFailure() {
    Sql("DROP TRIGGER IF EXISTS fail_next_job_update ON jobs");
    Sql("DROP FUNCTION IF EXISTS fail_next_job_update()");
    Sql("DROP SEQUENCE IF EXISTS job_update_failures");
  }

  static JobQueue::Options NoBackoff() {
    JobQueue::Options options;
    options.retry_backoff = std::chrono::milliseconds(0);
    return options;
  }

  // Runs one statement on the test's own connection; fails the test on an error.
  db::Result Sql(const std::string& sql, const std::vector<db::Param>& params = {}) {
    absl::StatusOr<db::Result> result = conn_->Exec(sql, params);
    EXPECT_TRUE(result.ok()) << sql << ": " << result.status();
    if (!result.ok()) return *conn_->Exec("SELECT 1 WHERE false");
    return std::move(*result);
  }

  void AddTile(const geo::TileKey& tile) {
    Sql("INSERT INTO tiles (z, x, y, bounds) SELECT $1::int, $2::int, $3::int,"
        " ST_Transform(ST_TileEnvelope($1::int, $2::int, $3::int), 4326) ON CONFLICT DO NOTHING",
        {Int(tile.z), Int(tile.x), Int(tile.y)});
  }

  // A pending job inserted without a notification, as a lost NOTIFY would leave it.
  int64_t InsertJob(JobKind kind, const geo::TileKey& tile, int max_attempts = 5) {
    AddTile(tile);
    db::Result inserted =
        Sql("INSERT INTO jobs (kind, z, x, y, max_attempts) VALUES ($1, $2, $3, $4, $5) RETURNING job_id",
            {db::Param::Text(std::string(JobKindName(kind))), Int(tile.z), Int(tile.x), Int(tile.y),
             Int(max_attempts)});
    return inserted.rows() == 1 ? inserted.GetInt64(0, 0) : -1;
  }

  std::string JobState(int64_t job_id) { return Column(job_id, "state"); }
  std::string Column(int64_t job_id, const std::string& column) {
    db::Result row =
        Sql(absl::StrCat("SELECT coalesce(", column, "::text, '') FROM jobs WHERE job_id = $1"), {Int(job_id)});
    return row.rows() == 1 ? std::string(row.Get(0, 0)) : "<missing>";
  }
  int64_t Count(const std::string& sql) {
    db::Result result = Sql(sql);
    return result.rows() == 1 ? result.GetInt64(0, 0) : -1;
  }
  int64_t TileVersion(const geo::TileKey& tile) {
    db::Result row = Sql("SELECT version FROM tiles WHERE z = $1 AND x = $2 AND y = $3",
                         {Int(tile.z), Int(tile.x), Int(tile.y)});
    return row.rows() == 1 ? row.GetInt64(0, 0) : -1;
  }

  static db::Param Int(int64_t value) { return db::Param::Text(absl::StrCat(value)); }

  // Writes of a worker's results for the tests: the tile's version.
  static absl::Status SetVersion(db::Connection& conn, const geo::TileKey& tile, int64_t version) {
    return conn
        .Exec("UPDATE tiles SET version = $4 WHERE z = $1 AND x = $2 AND y = $3",
              {Int(tile.z), Int(tile.x), Int(tile.y), Int(version)})
        .status();
  }

  std::optional<db::Connection> conn_;
  db::ConnectionPool pool_{db::testing::TestDatabase::Get().conninfo(), 24};
};

}  // namespace semedge::jobs::testing
