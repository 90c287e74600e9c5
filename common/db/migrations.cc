#include "common/db/migrations.h"

#include <algorithm>
#include <thread>

#include "absl/strings/str_cat.h"
#include "spdlog/logger.h"

namespace semedge::db {
namespace {

// Arbitrary but fixed: every semedge process takes this advisory lock to migrate.
constexpr const char* kMigrationLockKey = "7355608001";

absl::StatusOr<MigrationSummary> ApplyLocked(Connection& conn) {
  // An up-to-date schema needs no DDL, so roles without CREATE (the services' own roles of
  // deploy/docker-compose.yml, where a one-shot migration runs as the owner) pass this check.
  const int newest = Migrations().empty() ? 0 : Migrations().back().version;
  absl::StatusOr<Result> recorded = conn.Exec("SELECT to_regclass('schema_migrations') IS NOT NULL");
  if (!recorded.ok()) return recorded.status();
  if (recorded->Get(0, 0) == "t") {
    absl::StatusOr<Result> version = conn.Exec("SELECT coalesce(max(version), 0) FROM schema_migrations");
    if (!version.ok()) return version.status();
    if (version->GetInt64(0, 0) == newest) return MigrationSummary{newest, 0};
  }
  absl::Status created = conn.ExecScript(
      "CREATE TABLE IF NOT EXISTS schema_migrations ("
      "  version integer PRIMARY KEY,"
      "  name text NOT NULL,"
      "  applied_at timestamptz NOT NULL DEFAULT now())");
  if (!created.ok()) return created;
  absl::StatusOr<Result> current = conn.Exec("SELECT coalesce(max(version), 0) FROM schema_migrations");
  if (!current.ok()) return current.status();
  MigrationSummary summary;
  summary.schema_version = static_cast<int>(current->GetInt64(0, 0));
  if (summary.schema_version > newest) {
    return absl::FailedPreconditionError(absl::StrCat(
        "database schema is version ", summary.schema_version, ", this program knows up to ", newest));
  }
  for (const Migration& migration : Migrations()) {
    if (migration.version <= summary.schema_version) continue;
    absl::Status status = conn.ExecScript(absl::StrCat(
        "BEGIN;\n", migration.sql, "\n;INSERT INTO schema_migrations (version, name) VALUES (",
        migration.version, ", '", migration.name, "');\nCOMMIT;"));
    if (!status.ok()) {
      (void)conn.ExecScript("ROLLBACK");
      return absl::Status(status.code(), absl::StrCat("migration ", migration.name, ": ", status.message()));
    }
    summary.schema_version = migration.version;
    ++summary.applied;
  }
  return summary;
}

}  // namespace

absl::StatusOr<MigrationSummary> ApplyMigrations(Connection& conn) {
  absl::Status locked = conn.ExecScript(absl::StrCat("SELECT pg_advisory_lock(", kMigrationLockKey, ")"));
  if (!locked.ok()) return locked;
  absl::StatusOr<MigrationSummary> summary = ApplyLocked(conn);
  (void)conn.ExecScript(absl::StrCat("SELECT pg_advisory_unlock(", kMigrationLockKey, ")"));
  return summary;
}

absl::StatusOr<MigrationSummary> AwaitSchema(const std::string& conninfo,
                                             std::chrono::seconds wait,
                                             const std::function<void(const absl::Status&)>& on_retry) {
  const auto give_up = std::chrono::steady_clock::now() + wait;
  auto pause = std::chrono::milliseconds(200);
  while (true) {
    absl::StatusOr<Connection> conn = Connection::Open(conninfo);
    absl::Status status = conn.status();
    if (conn.ok()) {
      absl::StatusOr<MigrationSummary> summary = ApplyMigrations(*conn);
      if (summary.ok()) return summary;
      status = summary.status();
    }
    if (status.code() != absl::StatusCode::kUnavailable || std::chrono::steady_clock::now() + pause > give_up) {
      return status;
    }
    if (on_retry) on_retry(status);
    std::this_thread::sleep_for(pause);
    pause = std::min(pause * 2, std::chrono::milliseconds(5000));
  }
}

absl::StatusOr<MigrationSummary> AwaitSchemaLogged(const std::string& conninfo,
                                                   std::chrono::seconds wait,
                                                   spdlog::logger& logger) {
  absl::StatusOr<MigrationSummary> schema = AwaitSchema(conninfo, wait, [&](const absl::Status& status) {
    logger.warn("database_waiting error=\"{}\"", std::string(status.message()));
  });
  if (!schema.ok()) {
    logger.error("database_error error=\"{}\"", std::string(schema.status().message()));
  } else {
    logger.info("schema_ready version={} applied={}", schema->schema_version, schema->applied);
  }
  return schema;
}

}  // namespace semedge::db
