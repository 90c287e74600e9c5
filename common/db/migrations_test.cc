#include "common/db/migrations.h"

#include <thread>
#include <vector>

#include <gtest/gtest.h>

#include "common/db/embedded_postgis.h"
#include "common/db/test_database.h"

namespace semedge::db {
namespace {

TEST(Migrations, AreNumberedAscending) {
  ASSERT_FALSE(Migrations().empty());
  for (size_t i = 1; i < Migrations().size(); ++i) {
    EXPECT_LT(Migrations()[i - 1].version, Migrations()[i].version);
  }
}

TEST(Migrations, ApplyOnceFromManyProcessesAtOnce) {
  // A fresh cluster: the shared test database is already migrated.
  absl::StatusOr<std::unique_ptr<EmbeddedPostgis>> pg = EmbeddedPostgis::Start(EmbeddedPostgis::Options());
  ASSERT_TRUE(pg.ok()) << pg.status();
  constexpr int kStarters = 8;
  std::vector<absl::StatusOr<MigrationSummary>> summaries(kStarters, absl::UnknownError("not run"));
  std::vector<std::thread> threads;
  for (int i = 0; i < kStarters; ++i) {
    threads.emplace_back([&, i] {
      absl::StatusOr<Connection> conn = Connection::Open((*pg)->conninfo());
      summaries[i] = conn.ok() ? ApplyMigrations(*conn) : absl::StatusOr<MigrationSummary>(conn.status());
    });
  }
  for (std::thread& thread : threads) thread.join();
  int applied = 0;
  for (const auto& summary : summaries) {
    ASSERT_TRUE(summary.ok()) << summary.status();
    EXPECT_EQ(summary->schema_version, Migrations().back().version);
    applied += summary->applied;
  }
  EXPECT_EQ(applied, static_cast<int>(Migrations().size()));

  absl::StatusOr<Connection> conn = Connection::Open((*pg)->conninfo());
  ASSERT_TRUE(conn.ok());
  absl::StatusOr<Result> gist = conn->Exec(
      "SELECT count(*) FROM pg_indexes WHERE indexdef LIKE '%USING gist%' "
      "AND tablename IN ('submaps', 'tiles', 'edges')");
  ASSERT_TRUE(gist.ok());
  EXPECT_EQ(gist->GetInt64(0, 0), 4);  // submaps, tiles, edges (4326 and 3857)
  // Idempotent: nothing more to do.
  absl::StatusOr<MigrationSummary> again = ApplyMigrations(*conn);
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(again->applied, 0);
}

TEST(Migrations, RefuseANewerSchema) {
  absl::StatusOr<std::unique_ptr<EmbeddedPostgis>> pg = EmbeddedPostgis::Start(EmbeddedPostgis::Options());
  ASSERT_TRUE(pg.ok()) << pg.status();
  absl::StatusOr<Connection> conn = Connection::Open((*pg)->conninfo());
  ASSERT_TRUE(conn.ok());
  ASSERT_TRUE(ApplyMigrations(*conn).ok());
  ASSERT_TRUE(conn->ExecScript("INSERT INTO schema_migrations (version, name) VALUES (9999, 'future')").ok());
  EXPECT_EQ(ApplyMigrations(*conn).status().code(), absl::StatusCode::kFailedPrecondition);
}

TEST(EmbeddedPostgis, SurvivesARestart) {
  absl::StatusOr<std::unique_ptr<EmbeddedPostgis>> pg = EmbeddedPostgis::Start(EmbeddedPostgis::Options());
  ASSERT_TRUE(pg.ok()) << pg.status();
  {
    absl::StatusOr<Connection> conn = Connection::Open((*pg)->conninfo());
    ASSERT_TRUE(conn.ok());
    ASSERT_TRUE(conn->ExecScript("CREATE TABLE kept (v int); INSERT INTO kept VALUES (7)").ok());
  }
  ASSERT_TRUE((*pg)->Stop().ok());
  EXPECT_FALSE(Connection::Open((*pg)->conninfo()).ok());
  ASSERT_TRUE((*pg)->Restart().ok());
  absl::StatusOr<Connection> conn = Connection::Open((*pg)->url());
  ASSERT_TRUE(conn.ok()) << conn.status();
  absl::StatusOr<Result> result = conn->Exec("SELECT v FROM kept");
  ASSERT_TRUE(result.ok());
  EXPECT_EQ(result->GetInt64(0, 0), 7);
}

}  // namespace
}  // namespace semedge::db
