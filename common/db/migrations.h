#pragma once

#include <chrono>
#include <functional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "common/db/connection.h"

namespace spdlog {
class logger;
}  // namespace spdlog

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

// What a service does at start-up: connects to `conninfo` and applies the migrations, trying
// again with a growing pause (200 ms to 5 s) while the database is UNAVAILABLE (it may start
// after the service), for at most `wait`. `on_retry` (may be empty) hears of each failed try,
// for a log line. Errors other than UNAVAILABLE end the wait at once.
//
//   absl::StatusOr<MigrationSummary> schema = AwaitSchema(url, std::chrono::seconds(120),
//       [&](const absl::Status& s) { logger->warn("database_waiting error=\"{}\"", s.message()); });
absl::StatusOr<MigrationSummary> AwaitSchema(const std::string& conninfo,
                                             std::chrono::seconds wait,
                                             const std::function<void(const absl::Status&)>& on_retry);

// AwaitSchema as a service's start-up logs it: database_waiting per failed try, then
// schema_ready (version, migrations applied) or database_error.
absl::StatusOr<MigrationSummary> AwaitSchemaLogged(const std::string& conninfo,
                                                   std::chrono::seconds wait,
                                                   spdlog::logger& logger);

}  // namespace semedge::db
