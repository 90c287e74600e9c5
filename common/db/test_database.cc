#include "common/db/test_database.h"

#include <cstdlib>

#include <gtest/gtest.h>

#include "common/db/migrations.h"

namespace semedge::db::testing {

TestDatabase& TestDatabase::Get() {
  static TestDatabase* database = new TestDatabase();
  return *database;
}

TestDatabase::TestDatabase() {
  const char* url = std::getenv("SEMEDGE_DB_URL");
  if (url != nullptr && url[0] != '\0') {
    conninfo_ = url;
  } else {
    absl::StatusOr<std::unique_ptr<EmbeddedPostgis>> pg = EmbeddedPostgis::Start(EmbeddedPostgis::Options());
    if (!pg.ok()) {
      ADD_FAILURE() << pg.status();
      std::abort();
    }
    embedded_ = std::move(*pg);
    conninfo_ = embedded_->conninfo();
    // The cluster goes with the process; gtest's exit does not run static destructors.
    std::atexit([] { Get().embedded_.reset(); });
  }
  absl::StatusOr<Connection> conn = Connection::Open(conninfo_);
  if (!conn.ok() || !ApplyMigrations(*conn).ok()) {
    ADD_FAILURE() << "test database: cannot connect or migrate";
    std::abort();
  }
}

absl::Status TestDatabase::Reset() {
  absl::StatusOr<Connection> conn = Connection::Open(conninfo_);
  if (!conn.ok()) return conn.status();
  return conn->ExecScript(
      "TRUNCATE submaps, tiles, submap_tiles, jobs, aligned_poses, edges RESTART IDENTITY CASCADE");
}

}  // namespace semedge::db::testing
