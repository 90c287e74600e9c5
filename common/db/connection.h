#pragma once

#include <chrono>
#include <functional>
#include <condition_variable>
#include <cstdint>
#include <memory>
#include <mutex>
#include <optional>
#include <map>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

struct pg_conn;
struct pg_result;

namespace semedge::db {

// A statement parameter: text, or binary (bytea); NULL where `null` is set. BytesView refers
// to the caller's memory, which must outlive the statement (large blobs are not copied).
struct Param {
  std::string owned;
  const char* external_data = nullptr;
  size_t external_size = 0;
  bool binary = false;
  bool null = false;

  static Param Text(std::string text) { return Param{std::move(text), nullptr, 0, false, false}; }
  static Param Bytes(std::string bytes) { return Param{std::move(bytes), nullptr, 0, true, false}; }
  static Param BytesView(std::string_view bytes) {
    return Param{std::string(), bytes.data(), bytes.size(), true, false};
  }
  static Param Null() { return Param{std::string(), nullptr, 0, false, true}; }

  const char* data() const { return null ? nullptr : external_data ? external_data : owned.data(); }
  size_t size() const { return external_data ? external_size : owned.size(); }
};

// Rows of a query; values in PostgreSQL's text format.
class Result {
 public:
  explicit Result(pg_result* result);
  ~Result();
  Result(Result&& other) noexcept;
  Result& operator=(Result&& other) noexcept;
  Result(const Result&) = delete;
  Result& operator=(const Result&) = delete;

  int rows() const;
  int columns() const;
  bool IsNull(int row, int column) const;
  std::string_view Get(int row, int column) const;
  int64_t GetInt64(int row, int column) const;
  double GetDouble(int row, int column) const;
  // Rows affected by INSERT/UPDATE/DELETE.
  int64_t AffectedRows() const;

 private:
  pg_result* result_;
};

// One libpq connection. Errors map to absl codes: connection loss and server shutdown to
// UNAVAILABLE, unique violations to ALREADY_EXISTS, serialization failures and deadlocks to
// ABORTED, statement timeouts to DEADLINE_EXCEEDED, everything else to INTERNAL.
//
//   SEMEDGE_ASSIGN_OR_RETURN(Connection conn, Connection::Open(url));
//   SEMEDGE_ASSIGN_OR_RETURN(Result r, conn.Exec("SELECT $1::int + 1", {Param::Text("41")}));
class Connection {
 public:
  // `conninfo`: a libpq connection string or postgresql:// URL. Over TCP a lost peer is
  // noticed within about half a minute, not the kernel's quarter of an hour: the connect
  // timeout, TCP keepalives and the TCP user timeout have defaults (kNetworkDefaults) that
  // the conninfo's own settings override. The server gets the same keepalives and user
  // timeout for its end (tcp_keepalives_*, tcp_user_timeout): when a client vanishes inside a
  // transaction, say a worker cut off while it completes a job, the server ends the session
  // and its row locks go with it, instead of holding them for the kernel's two hours.
  static absl::StatusOr<Connection> Open(const std::string& conninfo);

  ~Connection();
  Connection(Connection&& other) noexcept;
  Connection& operator=(Connection&& other) noexcept;
  Connection(const Connection&) = delete;
  Connection& operator=(const Connection&) = delete;

  // Runs one statement with parameters ($1, $2, ...).
  absl::StatusOr<Result> Exec(const std::string& sql, const std::vector<Param>& params = {});
  // Runs a script of several statements without parameters.
  absl::Status ExecScript(const std::string& sql);

  // Prepares `sql` as the statement `name` on this connection unless done before (the server
  // then parses and plans it once, not at every execution); run it with PQexecPrepared on
  // raw(). Each connection keeps its own: a new connection prepares again. INTERNAL where
  // `name` was prepared with other SQL before.
  absl::Status EnsurePrepared(const std::string& name, const std::string& sql, int num_params);
  // Runs the statement `name`, prepared from `sql` on its first use on this connection (see
  // EnsurePrepared). Results come in PostgreSQL's binary format where `binary_results` is set
  // (a bytea then arrives as its raw bytes), else as text.
  absl::StatusOr<Result> ExecPrepared(const std::string& name, const std::string& sql,
                                      const std::vector<Param>& params, bool binary_results = false);

  // False after the server went away; such a connection is thrown away, not reused.
  bool IsHealthy() const;
  // A connection setting in effect (libpq keyword, e.g. "keepalives_idle"); unset if unknown.
  std::optional<std::string> Option(std::string_view keyword) const;

  // Waits up to `timeout` for a NOTIFY on a channel this connection LISTENs on; returns the
  // channel names and payloads received (possibly none).
  absl::StatusOr<std::vector<std::pair<std::string, std::string>>> WaitForNotifications(
      std::chrono::milliseconds timeout);

  pg_conn* raw() { return conn_; }

 private:
  explicit Connection(pg_conn* conn) : conn_(conn) {}
  // Sets the server's TCP keepalives and user timeout to this connection's own (over TCP).
  absl::Status ShareNetworkSettings();
  absl::Status ErrorStatus(pg_result* result, const std::string& what) const;
  // `result` as a Result, or its error (the result then freed).
  absl::StatusOr<Result> Checked(pg_result* result, const std::string& what);

  pg_conn* conn_;
  // Statements prepared on this connection, by name, with their SQL.
  std::map<std::string, std::string> prepared_;
};

// Runs `body` on `conn` between BEGIN and COMMIT; an error of `body` (or of the commit) rolls
// back and is returned.
//
//   SEMEDGE_RETURN_IF_ERROR(InTransaction(conn, [&]() -> absl::Status {
//     SEMEDGE_RETURN_IF_ERROR(conn.Exec("UPDATE ...").status());
//     return conn.Exec("INSERT ...").status();
//   }));
absl::Status InTransaction(Connection& conn, const std::function<absl::Status()>& body);

// A bounded pool of connections to one database. Broken connections are dropped when handed
// back, so that the pool reconnects by itself once the database is reachable again.
//
//   ConnectionPool pool(url, 8);
//   SEMEDGE_ASSIGN_OR_RETURN(ConnectionPool::Lease conn, pool.Acquire());
//   conn->Exec("SELECT 1");
class ConnectionPool {
 public:
  class Lease {
   public:
    Lease(ConnectionPool* pool, std::unique_ptr<Connection> conn)
        : pool_(pool), conn_(std::move(conn)) {}
    ~Lease();
    Lease(Lease&& other) noexcept = default;
    Lease& operator=(Lease&&) = delete;
    Connection* operator->() { return conn_.get(); }
    Connection& operator*() { return *conn_; }

   private:
    ConnectionPool* pool_;
    std::unique_ptr<Connection> conn_;
  };

  ConnectionPool(std::string conninfo, int max_connections);

  // A connection, opened if none is idle; waits while `max_connections` are leased, up to
  // `timeout` (then RESOURCE_EXHAUSTED). UNAVAILABLE when the database cannot be reached.
  absl::StatusOr<Lease> Acquire(std::chrono::milliseconds timeout = std::chrono::seconds(10));

  const std::string& conninfo() const { return conninfo_; }

 private:
  void Release(std::unique_ptr<Connection> conn);

  const std::string conninfo_;
  const int max_connections_;
  std::mutex mutex_;
  std::condition_variable released_;
  std::vector<std::unique_ptr<Connection>> idle_;
  int leased_ = 0;
};

}  // namespace semedge::db
