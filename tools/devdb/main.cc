// semedge-devdb: a throwaway PostGIS for the demo and for trying things out. Starts a cluster
// in a temp dir, applies the schema, prints `SEMEDGE_DB_URL='<url>'` on stdout, and deletes
// everything when interrupted (SIGINT/SIGTERM).
//
//   build/bin/semedge-devdb > /tmp/db.env &    then    source /tmp/db.env

#include <signal.h>

#include <iostream>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/flags/usage.h"
#include "common/db/connection.h"
#include "common/db/embedded_postgis.h"
#include "common/db/migrations.h"

ABSL_FLAG(bool, durable, false, "fsync commits (slower; for honest benchmarks)");

int main(int argc, char** argv) {
  absl::SetProgramUsageMessage("semedge-devdb: a throwaway PostGIS on a unix socket");
  absl::ParseCommandLine(argc, argv);
  sigset_t stop_signals;
  sigemptyset(&stop_signals);
  sigaddset(&stop_signals, SIGINT);
  sigaddset(&stop_signals, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &stop_signals, nullptr);

  semedge::db::EmbeddedPostgis::Options options;
  options.durable = absl::GetFlag(FLAGS_durable);
  auto pg = semedge::db::EmbeddedPostgis::Start(options);
  if (!pg.ok()) {
    std::cerr << pg.status().message() << "\n";
    return 1;
  }
  auto conn = semedge::db::Connection::Open((*pg)->conninfo());
  if (!conn.ok() || !semedge::db::ApplyMigrations(*conn).ok()) {
    std::cerr << "semedge-devdb: cannot migrate the new database\n";
    return 1;
  }
  std::cout << "SEMEDGE_DB_URL='" << (*pg)->url() << "'" << std::endl;
  int signal_number = 0;
  sigwait(&stop_signals, &signal_number);
  return 0;
}
