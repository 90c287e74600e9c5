#include "common/db/connection.h"

#include <poll.h>

#include <array>
#include <cstdlib>
#include <cstring>
#include <utility>

#include <libpq-fe.h>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/strip.h"
#include "common/util/status_macros.h"

namespace semedge::db {

Result::Result(pg_result* result) : result_(result) {}
Result::~Result() {
  if (result_ != nullptr) PQclear(result_);
}
Result::Result(Result&& other) noexcept : result_(other.result_) { other.result_ = nullptr; }
Result& Result::operator=(Result&& other) noexcept {
  if (this != &other) {
    if (result_ != nullptr) PQclear(result_);
    result_ = other.result_;
    other.result_ = nullptr;
  }
  return *this;
}
int Result::rows() const { return PQntuples(result_); }
int Result::columns() const { return PQnfields(result_); }
bool Result::IsNull(int row, int column) const { return PQgetisnull(result_, row, column) != 0; }
std::string_view Result::Get(int row, int column) const {
  return std::string_view(PQgetvalue(result_, row, column),
                          static_cast<size_t>(PQgetlength(result_, row, column)));
}
int64_t Result::GetInt64(int row, int column) const {
  return std::strtoll(PQgetvalue(result_, row, column), nullptr, 10);
}
double Result::GetDouble(int row, int column) const {
  return std::strtod(PQgetvalue(result_, row, column), nullptr);
}
int64_t Result::AffectedRows() const {
  const char* tuples = PQcmdTuples(result_);
  return tuples[0] == '\0' ? 0 : std::strtoll(tuples, nullptr, 10);
}

namespace {

// libpq settings for a network that can fail silently (a partition, a peer gone without a
// FIN): connect within 10 s; probe an idle connection after 10 s, every 5 s, 3 times; give up
// on data unacknowledged for 20 s. Listed before "dbname", whose expansion overrides them.
constexpr std::array<std::pair<const char*, const char*>, 6> kNetworkDefaults = {{
    {"connect_timeout", "10"},
    {"keepalives", "1"},
    {"keepalives_idle", "10"},
    {"keepalives_interval", "5"},
    {"keepalives_count", "3"},
    {"tcp_user_timeout", "20000"},
}};

// The server's counterparts of libpq's settings above, which it applies to its own end of
// the connection.
struct ServerNetworkSetting {
  const char* client;
  const char* server;
  // Off where the client turned keepalives off.
  bool keepalive;
  // The first server version (PQserverVersion) that has it.
  int min_server_version;
};
constexpr std::array<ServerNetworkSetting, 4> kServerNetworkSettings = {{
    {"keepalives_idle", "tcp_keepalives_idle", true, 0},
    {"keepalives_interval", "tcp_keepalives_interval", true, 0},
    {"keepalives_count", "tcp_keepalives_count", true, 0},
    {"tcp_user_timeout", "tcp_user_timeout", false, 120000},
}};

}  // namespace

absl::Status Connection::ShareNetworkSettings() {
  const char* host = PQhost(conn_);
  if (host == nullptr || host[0] == '/' || host[0] == '@') return absl::OkStatus();  // a Unix socket
  const bool keepalives = Option("keepalives").value_or("1") != "0";
  for (const ServerNetworkSetting& setting : kServerNetworkSettings) {
    if (setting.keepalive && !keepalives) continue;
    if (setting.min_server_version > PQserverVersion(conn_)) continue;
    int value = 0;
    // Unset or 0 leaves the server's default (the kernel's) in place.
    if (!absl::SimpleAtoi(Option(setting.client).value_or(""), &value) || value <= 0) continue;
    SEMEDGE_RETURN_IF_ERROR(ExecScript(absl::StrCat("SET ", setting.server, " = ", value)));
  }
  return absl::OkStatus();
}

absl::StatusOr<Connection> Connection::Open(const std::string& conninfo) {
  std::array<const char*, kNetworkDefaults.size() + 2> keywords{};
  std::array<const char*, kNetworkDefaults.size() + 2> values{};
  for (size_t i = 0; i < kNetworkDefaults.size(); ++i) {
    keywords[i] = kNetworkDefaults[i].first;
    values[i] = kNetworkDefaults[i].second;
  }
  keywords[kNetworkDefaults.size()] = "dbname";
  values[kNetworkDefaults.size()] = conninfo.c_str();
  pg_conn* conn = PQconnectdbParams(keywords.data(), values.data(), /*expand_dbname=*/1);
  if (conn == nullptr) return absl::ResourceExhaustedError("database: out of memory");
  if (PQstatus(conn) != CONNECTION_OK) {
    std::string message(absl::StripTrailingAsciiWhitespace(PQerrorMessage(conn)));
    PQfinish(conn);
    return absl::UnavailableError(absl::StrCat("database: cannot connect: ", message));
  }
  // Notices (e.g. "relation already exists, skipping") are not errors; keep stderr clean.
  PQsetNoticeProcessor(conn, [](void*, const char*) {}, nullptr);
  Connection connection(conn);
  SEMEDGE_RETURN_IF_ERROR(connection.ShareNetworkSettings());
  return connection;
}

Connection::~Connection() {
  if (conn_ != nullptr) PQfinish(conn_);
}
Connection::Connection(Connection&& other) noexcept : conn_(other.conn_), prepared_(std::move(other.prepared_)) {
  other.conn_ = nullptr;
  other.prepared_.clear();
}
Connection& Connection::operator=(Connection&& other) noexcept {
  if (this != &other) {
    if (conn_ != nullptr) PQfinish(conn_);
    conn_ = other.conn_;
    prepared_ = std::move(other.prepared_);
    other.conn_ = nullptr;
    other.prepared_.clear();
  }
  return *this;
}

std::optional<std::string> Connection::Option(std::string_view keyword) const {
  if (conn_ == nullptr) return std::nullopt;
  PQconninfoOption* options = PQconninfo(conn_);
  if (options == nullptr) return std::nullopt;
  std::optional<std::string> value;
  for (PQconninfoOption* o = options; o->keyword != nullptr; ++o) {
    if (keyword == o->keyword && o->val != nullptr) value = o->val;
  }
  PQconninfoFree(options);
  return value;
}

bool Connection::IsHealthy() const { return conn_ != nullptr && PQstatus(conn_) == CONNECTION_OK; }

absl::Status Connection::ErrorStatus(pg_result* result, const std::string& what) const {
  const char* sqlstate = result != nullptr ? PQresultErrorField(result, PG_DIAG_SQLSTATE) : nullptr;
  const std::string state = sqlstate != nullptr ? sqlstate : "";
  const std::string message = absl::StrCat(
      "database: ", what, ": ", absl::StripTrailingAsciiWhitespace(PQerrorMessage(conn_)),
      state.empty() ? "" : absl::StrCat(" (SQLSTATE ", state, ")"));
  if (PQstatus(conn_) != CONNECTION_OK || state.rfind("08", 0) == 0 || state == "57P01" ||
      state == "57P02" || state == "57P03") {
    return absl::UnavailableError(message);
  }
  if (state == "23505") return absl::AlreadyExistsError(message);
  if (state == "40001" || state == "40P01") return absl::AbortedError(message);
  if (state == "57014") return absl::DeadlineExceededError(message);
  return absl::InternalError(message);
}

namespace {

// libpq's parallel arrays of parameter values, lengths and formats.
struct ParamArrays {
  explicit ParamArrays(const std::vector<Param>& params)
      : values(params.size()), lengths(params.size()), formats(params.size()) {
    for (size_t i = 0; i < params.size(); ++i) {
      values[i] = params[i].data();
      lengths[i] = static_cast<int>(params[i].size());
      formats[i] = params[i].binary ? 1 : 0;
    }
  }
  int count() const { return static_cast<int>(values.size()); }

  std::vector<const char*> values;
  std::vector<int> lengths;
  std::vector<int> formats;
};

}  // namespace

absl::StatusOr<Result> Connection::Checked(pg_result* result, const std::string& what) {
  const ExecStatusType status = result != nullptr ? PQresultStatus(result) : PGRES_FATAL_ERROR;
  if (status != PGRES_COMMAND_OK && status != PGRES_TUPLES_OK) {
    absl::Status error = ErrorStatus(result, what);
    if (result != nullptr) PQclear(result);
    return error;
  }
  return Result(result);
}

absl::StatusOr<Result> Connection::Exec(const std::string& sql, const std::vector<Param>& params) {
  const ParamArrays arrays(params);
  return Checked(PQexecParams(conn_, sql.c_str(), arrays.count(), nullptr, arrays.values.data(),
                              arrays.lengths.data(), arrays.formats.data(), 0),
                 "statement failed");
}

absl::StatusOr<Result> Connection::ExecPrepared(const std::string& name, const std::string& sql,
                                                const std::vector<Param>& params, bool binary_results) {
  SEMEDGE_RETURN_IF_ERROR(EnsurePrepared(name, sql, static_cast<int>(params.size())));
  const ParamArrays arrays(params);
  return Checked(PQexecPrepared(conn_, name.c_str(), arrays.count(), arrays.values.data(), arrays.lengths.data(),
                                arrays.formats.data(), binary_results ? 1 : 0),
                 absl::StrCat(name, " failed"));
}

absl::Status Connection::EnsurePrepared(const std::string& name, const std::string& sql, int num_params) {
  if (auto it = prepared_.find(name); it != prepared_.end()) {
    if (it->second == sql) return absl::OkStatus();
    return absl::InternalError(absl::StrCat("statement ", name, " was prepared with other SQL on this connection"));
  }
  pg_result* result = PQprepare(conn_, name.c_str(), sql.c_str(), num_params, nullptr);
  const ExecStatusType status = result != nullptr ? PQresultStatus(result) : PGRES_FATAL_ERROR;
  absl::Status outcome = absl::OkStatus();
  if (status != PGRES_COMMAND_OK) {
    outcome = ErrorStatus(result, absl::StrCat("preparing ", name, " failed"));
  } else {
    prepared_.emplace(name, sql);
  }
  if (result != nullptr) PQclear(result);
  return outcome;
}

absl::Status Connection::ExecScript(const std::string& sql) {
  pg_result* result = PQexec(conn_, sql.c_str());
  const ExecStatusType status = result != nullptr ? PQresultStatus(result) : PGRES_FATAL_ERROR;
  absl::Status outcome = absl::OkStatus();
  if (status != PGRES_COMMAND_OK && status != PGRES_TUPLES_OK) {
    outcome = ErrorStatus(result, "script failed");
  }
  if (result != nullptr) PQclear(result);
  return outcome;
}

absl::StatusOr<std::vector<std::pair<std::string, std::string>>> Connection::WaitForNotifications(
    std::chrono::milliseconds timeout) {
  std::vector<std::pair<std::string, std::string>> notifications;
  auto drain = [&]() {
    while (PGnotify* notify = PQnotifies(conn_)) {
      notifications.emplace_back(notify->relname, notify->extra);
      PQfreemem(notify);
    }
  };
  if (PQconsumeInput(conn_) == 0) return ErrorStatus(nullptr, "listen");
  drain();
  if (!notifications.empty()) return notifications;
  pollfd fd{PQsocket(conn_), POLLIN, 0};
  const int ready = poll(&fd, 1, static_cast<int>(timeout.count()));
  if (ready > 0) {
    if (PQconsumeInput(conn_) == 0) return ErrorStatus(nullptr, "listen");
    drain();
  }
  return notifications;
}

ConnectionPool::Lease::~Lease() {
  if (pool_ != nullptr && conn_ != nullptr) pool_->Release(std::move(conn_));
}

ConnectionPool::ConnectionPool(std::string conninfo, int max_connections)
    : conninfo_(std::move(conninfo)), max_connections_(max_connections) {}

absl::StatusOr<ConnectionPool::Lease> ConnectionPool::Acquire(std::chrono::milliseconds timeout) {
  std::unique_lock<std::mutex> lock(mutex_);
  if (!released_.wait_for(lock, timeout, [this] { return leased_ < max_connections_; })) {
    return absl::ResourceExhaustedError(
        absl::StrCat("database: all ", max_connections_, " connections busy"));
  }
  ++leased_;
  if (!idle_.empty()) {
    std::unique_ptr<Connection> conn = std::move(idle_.back());
    idle_.pop_back();
    return Lease(this, std::move(conn));
  }
  lock.unlock();
  absl::StatusOr<Connection> conn = Connection::Open(conninfo_);
  if (!conn.ok()) {
    lock.lock();
    --leased_;
    released_.notify_one();
    return conn.status();
  }
  return Lease(this, std::make_unique<Connection>(std::move(*conn)));
}

void ConnectionPool::Release(std::unique_ptr<Connection> conn) {
  std::lock_guard<std::mutex> lock(mutex_);
  --leased_;
  if (conn->IsHealthy()) {
    idle_.push_back(std::move(conn));
  } else {
    // Its peers were opened at the same time and have likely failed too.
    idle_.clear();
  }
  released_.notify_one();
}

absl::Status InTransaction(Connection& conn, const std::function<absl::Status()>& body) {
  if (absl::Status begin = conn.ExecScript("BEGIN"); !begin.ok()) return begin;
  absl::Status status = body();
  if (status.ok()) status = conn.ExecScript("COMMIT");
  if (!status.ok()) (void)conn.ExecScript("ROLLBACK");
  return status;
}

}  // namespace semedge::db
