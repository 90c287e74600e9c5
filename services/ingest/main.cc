// semedge-ingest: the write path. Vehicles upload compressed submaps over gRPC; each is
// validated and committed to PostGIS with its footprint and a merge job per touched tile.
//
//   semedge-ingest --listen 0.0.0.0:50051 --db_url postgresql://... --token_secret_file F
//   semedge-ingest --token_secret_file F --issue_token car-17     (prints a vehicle token)
//   semedge-ingest --db_url postgresql://... --migrate_only        (schema up to date, exit)
//   semedge-ingest ... --tls_cert_file ingest.crt --tls_key_file ingest.key   (gRPC over TLS)
//
// Every flag falls back to an environment variable: SEMEDGE_DB_URL, SEMEDGE_INGEST_LISTEN,
// SEMEDGE_TOKEN_SECRET_FILE (or the secret itself in SEMEDGE_TOKEN_SECRET), SEMEDGE_LOG_LEVEL,
// SEMEDGE_TLS_CERT_FILE, SEMEDGE_TLS_KEY_FILE.

#include <signal.h>

#include <cstdlib>
#include <iostream>
#include <thread>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "common/auth/tls.h"
#include "absl/flags/usage.h"
#include "common/auth/token.h"
#include "common/db/connection.h"
#include "common/db/migrations.h"
#include "common/util/env.h"
#include "common/util/logging.h"
#include "services/ingest/ingest_core.h"
#include "services/ingest/ingest_service.h"

ABSL_FLAG(std::string, listen, "", "host:port to serve on (default 0.0.0.0:50051)");
ABSL_FLAG(std::string, db_url, "", "PostgreSQL connection string or URL");
ABSL_FLAG(std::string, token_secret_file, "", "file holding the vehicle-token signing secret");
ABSL_FLAG(std::string, issue_token, "", "print the token of this vehicle and exit");
ABSL_FLAG(bool, migrate_only, false, "bring the database schema up to date and exit (as the schema's owner)");
ABSL_FLAG(uint64_t, max_upload_bytes, 16u << 20, "largest accepted compressed submap, bytes");
ABSL_FLAG(int, max_concurrent_uploads, 32, "uploads in flight before RESOURCE_EXHAUSTED");
ABSL_FLAG(double, vehicle_rate_per_s, 0.0, "uploads per second per vehicle before RESOURCE_EXHAUSTED (0: no limit)");
ABSL_FLAG(double, vehicle_burst, 10.0, "uploads a vehicle may start at once within its rate");
ABSL_FLAG(std::string, tls_cert_file, "", "PEM certificate chain: serve gRPC over TLS (with --tls_key_file)");
ABSL_FLAG(std::string, tls_key_file, "", "PEM private key of --tls_cert_file");
ABSL_FLAG(int, db_connections, 16, "size of the database connection pool");
ABSL_FLAG(int, db_wait_s, 120, "how long to wait for the database at start-up, seconds");
ABSL_FLAG(int, shutdown_grace_s, 30, "longest wait for in-flight uploads at shutdown, seconds");
ABSL_FLAG(std::string, log_level, "", "trace, debug, info, warn or error (default info)");

namespace {

using semedge::util::FlagOrEnv;

absl::StatusOr<std::string> LoadSecret() {
  const std::string file = FlagOrEnv(absl::GetFlag(FLAGS_token_secret_file), "SEMEDGE_TOKEN_SECRET_FILE", "");
  if (!file.empty()) return semedge::auth::ReadSecretFile(file);
  const char* secret = std::getenv("SEMEDGE_TOKEN_SECRET");
  if (secret != nullptr && std::string(secret).size() >= 16) return std::string(secret);
  return absl::InvalidArgumentError(
      "no token secret: pass --token_secret_file or set SEMEDGE_TOKEN_SECRET (at least 16 bytes)");
}

// --migrate_only: a deployment's one-shot migration, so the services can run as roles that
// may not change the schema.
int MigrateOnly(const std::string& db_url, const std::shared_ptr<spdlog::logger>& logger) {
  return semedge::db::AwaitSchemaLogged(db_url, std::chrono::seconds(absl::GetFlag(FLAGS_db_wait_s)), *logger).ok() ? 0
                                                                                                                     : 1;
}

}  // namespace

int main(int argc, char** argv) {
  absl::SetProgramUsageMessage("semedge-ingest: receives submap uploads from vehicles");
  absl::ParseCommandLine(argc, argv);
  auto logger = semedge::util::MakeServiceLogger(
      "ingest", FlagOrEnv(absl::GetFlag(FLAGS_log_level), "SEMEDGE_LOG_LEVEL", "info"));

  if (absl::GetFlag(FLAGS_migrate_only)) {
    const std::string db_url = FlagOrEnv(absl::GetFlag(FLAGS_db_url), "SEMEDGE_DB_URL", "");
    if (db_url.empty()) {
      logger->error("config_error error=\"no database: pass --db_url or set SEMEDGE_DB_URL\"");
      return 2;
    }
    return MigrateOnly(db_url, logger);
  }

  absl::StatusOr<std::string> secret = LoadSecret();
  if (!secret.ok()) {
    logger->error("config_error error=\"{}\"", secret.status().message());
    return 2;
  }
  const semedge::auth::TokenAuthority authority(*secret);
  if (!absl::GetFlag(FLAGS_issue_token).empty()) {
    std::cout << authority.Issue(absl::GetFlag(FLAGS_issue_token)) << "\n";
    return 0;
  }

  const std::string db_url = FlagOrEnv(absl::GetFlag(FLAGS_db_url), "SEMEDGE_DB_URL", "");
  if (db_url.empty()) {
    logger->error("config_error error=\"no database: pass --db_url or set SEMEDGE_DB_URL\"");
    return 2;
  }

  // Block the stop signals in every thread; the main thread waits for them below.
  sigset_t stop_signals;
  sigemptyset(&stop_signals);
  sigaddset(&stop_signals, SIGINT);
  sigaddset(&stop_signals, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &stop_signals, nullptr);

  // Wait for the database (it may start after us), then bring the schema up to date.
  if (!semedge::db::AwaitSchemaLogged(db_url, std::chrono::seconds(absl::GetFlag(FLAGS_db_wait_s)), *logger).ok()) {
    return 1;
  }

  semedge::db::ConnectionPool pool(db_url, absl::GetFlag(FLAGS_db_connections));
  semedge::ingest::IngestCore::Options core_options;
  core_options.max_upload_bytes = absl::GetFlag(FLAGS_max_upload_bytes);
  if (absl::Status valid = core_options.Validate(); !valid.ok()) {
    logger->error("config_error error=\"{}\"", valid.message());
    return 2;
  }
  semedge::ingest::IngestCore core(core_options, &pool, logger);

  semedge::ingest::IngestServer::Options server_options;
  server_options.listen_address = FlagOrEnv(absl::GetFlag(FLAGS_listen), "SEMEDGE_INGEST_LISTEN", "0.0.0.0:50051");
  server_options.service.max_concurrent_uploads = absl::GetFlag(FLAGS_max_concurrent_uploads);
  server_options.service.rate_limit.rate_per_s = absl::GetFlag(FLAGS_vehicle_rate_per_s);
  server_options.service.rate_limit.burst = absl::GetFlag(FLAGS_vehicle_burst);
  if (!(server_options.service.rate_limit.rate_per_s >= 0.0 && server_options.service.rate_limit.burst >= 1.0)) {
    logger->error("config_error error=\"--vehicle_rate_per_s must be >= 0 and --vehicle_burst >= 1\"");
    return 2;
  }
  server_options.shutdown_grace = std::chrono::seconds(absl::GetFlag(FLAGS_shutdown_grace_s));
  const std::string tls_cert = FlagOrEnv(absl::GetFlag(FLAGS_tls_cert_file), "SEMEDGE_TLS_CERT_FILE", "");
  const std::string tls_key = FlagOrEnv(absl::GetFlag(FLAGS_tls_key_file), "SEMEDGE_TLS_KEY_FILE", "");
  if (tls_cert.empty() != tls_key.empty()) {
    logger->error("config_error error=\"TLS needs both --tls_cert_file and --tls_key_file\"");
    return 2;
  }
  if (!tls_cert.empty()) {
    absl::StatusOr<std::shared_ptr<grpc::ServerCredentials>> credentials =
        semedge::auth::TlsServerCredentials(tls_cert, tls_key);
    if (!credentials.ok()) {
      logger->error("config_error error=\"{}\"", credentials.status().message());
      return 2;
    }
    server_options.credentials = *credentials;
  }
  auto server = semedge::ingest::IngestServer::Start(server_options, &core, &pool, &authority, logger);
  if (!server.ok()) {
    logger->error("listen_error error=\"{}\"", server.status().message());
    return 1;
  }

  int signal_number = 0;
  sigwait(&stop_signals, &signal_number);
  logger->info("shutdown_requested signal={}", signal_number);
  (*server)->Shutdown();
  return 0;
}
