#pragma once

#include <memory>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace semedge::db {

// A throwaway PostgreSQL cluster with PostGIS in a temp dir, reachable through a unix socket
// in that dir (and on 127.0.0.1 where asked); deleted when the object goes. For tests, the
// demo and benchmarks.
// Run as root, the server runs as the `postgres` user (initdb refuses root).
//
//   auto pg = EmbeddedPostgis::Start(EmbeddedPostgis::Options());
//   Connection conn = *Connection::Open((*pg)->conninfo());
class EmbeddedPostgis {
 public:
  struct Options {
    // PostgreSQL's bin dir; empty: the newest /usr/lib/postgresql/*/bin.
    std::string bin_dir;
    // Name of the database created with the postgis extension.
    std::string database = "semedge";
    // Durable commits (fsync); off makes tests fast, on makes benchmarks honest.
    bool durable = false;
    int max_connections = 200;
    // Also listen on 127.0.0.1, at a port free at the start (tcp_conninfo()).
    bool listen_tcp = false;
  };

  static absl::StatusOr<std::unique_ptr<EmbeddedPostgis>> Start(const Options& options);
  ~EmbeddedPostgis();

  // libpq connection string of the database.
  const std::string& conninfo() const { return conninfo_; }
  // The same as a postgresql:// URL.
  std::string url() const;
  // The database over TCP on 127.0.0.1 (Options::listen_tcp), else empty.
  std::string tcp_conninfo() const;
  const std::string& dir() const { return dir_; }

  // Stops the server: `fast` rolls back open transactions and disconnects clients;
  // otherwise `immediate`, like a crash (recovery runs at the next start).
  absl::Status Stop(bool fast = true);
  // Starts the stopped server again on the same data.
  absl::Status Restart();
  bool running() const { return running_; }

 private:
  EmbeddedPostgis(Options options, std::string dir);
  absl::Status Launch();
  absl::Status RunTool(const std::string& tool, const std::vector<std::string>& args) const;

  const Options options_;
  const std::string dir_;
  std::string bin_dir_;
  std::string conninfo_;
  // The server's port, for TCP and the socket's name alike.
  int port_ = 5432;
  bool running_ = false;
};

}  // namespace semedge::db
