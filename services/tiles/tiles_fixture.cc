// semedge-tiles-fixture: a throwaway PostGIS holding a small published map, for the client
// tests (GDAL, Python gRPC, the browser) and for trying the server by hand.
//
//   semedge-tiles-fixture --conninfo_file /tmp/db.txt &   # prints the conninfo, then waits
//   semedge-tiles --db_url "$(cat /tmp/db.txt)"
//
// The map: the 2x2 processing tiles at (9.5215 E, 47.1410 N), each with 10 edges whose
// classes cycle through lane_marking, drivable_area, crosswalk, stop_line and arrow, at
// heights near 450 m. Runs until SIGTERM/SIGINT or until stdin closes.

#include <signal.h>
#include <unistd.h>

#include <fstream>
#include <iostream>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "common/db/embedded_postgis.h"
#include "common/db/migrations.h"
#include "services/tiles/tiles_core.h"
#include "services/tiles/tiles_test_util.h"

ABSL_FLAG(std::string, conninfo_file, "", "where to write the database's conninfo");
ABSL_FLAG(int, edges_per_tile, 10, "edges in each of the 2x2 processing tiles");
ABSL_FLAG(bool, watch_stdin, false, "also stop when stdin reaches EOF");

int main(int argc, char** argv) {
  absl::ParseCommandLine(argc, argv);
  sigset_t stop_signals;
  sigemptyset(&stop_signals);
  sigaddset(&stop_signals, SIGINT);
  sigaddset(&stop_signals, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &stop_signals, nullptr);

  auto pg = semedge::db::EmbeddedPostgis::Start(semedge::db::EmbeddedPostgis::Options());
  if (!pg.ok()) {
    std::cerr << "fixture: " << pg.status() << "\n";
    return 1;
  }
  auto conn = semedge::db::Connection::Open((*pg)->conninfo());
  if (!conn.ok() || !semedge::db::ApplyMigrations(*conn).ok()) {
    std::cerr << "fixture: cannot migrate\n";
    return 1;
  }
  for (int dx = 0; dx < 2; ++dx) {
    for (int dy = 0; dy < 2; ++dy) {
      const semedge::geo::TileKey tile = semedge::tiles::testing::TestProcessingTile(dx, dy);
      const auto edges = semedge::tiles::testing::StripedEdges(
          tile, absl::GetFlag(FLAGS_edges_per_tile), semedge::tiles::KnownClasses());
      if (absl::Status status = semedge::tiles::testing::PublishTile(*conn, tile, 1, edges); !status.ok()) {
        std::cerr << "fixture: " << status << "\n";
        return 1;
      }
    }
  }
  if (const std::string file = absl::GetFlag(FLAGS_conninfo_file); !file.empty()) {
    std::ofstream(file + ".tmp") << (*pg)->conninfo() << "\n";
    std::rename((file + ".tmp").c_str(), file.c_str());
  }
  std::cout << (*pg)->conninfo() << std::endl;
  if (absl::GetFlag(FLAGS_watch_stdin)) {
    std::thread([] {
      char buffer[256];
      while (read(0, buffer, sizeof(buffer)) > 0) {
      }
      kill(getpid(), SIGTERM);
    }).detach();
  }
  int signal_number = 0;
  sigwait(&stop_signals, &signal_number);
  return 0;
}
