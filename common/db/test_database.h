#pragma once

#include <memory>
#include <string>

#include "common/db/connection.h"
#include "common/db/embedded_postgis.h"

namespace semedge::db::testing {

// The database of a test binary: SEMEDGE_DB_URL where set, otherwise one throwaway PostGIS
// cluster started on first use and shared by the binary's tests, with the schema migrated.
//
//   class MyTest : public ::testing::Test {
//     void SetUp() override { ASSERT_TRUE(TestDatabase::Get().Reset().ok()); }
//   };
class TestDatabase {
 public:
  static TestDatabase& Get();

  const std::string& conninfo() const { return conninfo_; }
  // Empties every semedge table (the schema stays).
  absl::Status Reset();
  absl::StatusOr<Connection> Connect() const { return Connection::Open(conninfo_); }

  // The embedded cluster, for tests that stop and restart it; null with SEMEDGE_DB_URL.
  EmbeddedPostgis* embedded() { return embedded_.get(); }

 private:
  TestDatabase();
  std::unique_ptr<EmbeddedPostgis> embedded_;
  std::string conninfo_;
};

}  // namespace semedge::db::testing
