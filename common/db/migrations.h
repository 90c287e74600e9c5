#pragma once

#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "common/db/connection.h"

namespace semedge::db {

// A schema migration from deploy/migrations/NNNN_name.sql, compiled into every program.
struct Migration {
  int version;
  const char* name;
  const char* sql;
};

// All migrations, by ascending version.
const std::vector<Migration>& Migrations();

struct MigrationSummary {
  int schema_version = 0;
  int applied = 0;  // migrations applied by this call
};

// Brings the database to the newest schema. Safe when several processes start at once: they
// serialize on an advisory lock and each migration runs in its own transaction, recorded in
// schema_migrations. Fails if the database has a newer schema than this program knows.
absl::StatusOr<MigrationSummary> ApplyMigrations(Connection& conn);

}  // namespace semedge::db
