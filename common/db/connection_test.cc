#include "common/db/connection.h"

#include <gtest/gtest.h>
#include <libpq-fe.h>

#include <memory>
#include <string>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "common/db/embedded_postgis.h"
#include "common/db/test_database.h"

namespace semedge::db {
namespace {

using testing::TestDatabase;

TEST(Connection, RunsParameterizedStatements) {
  absl::StatusOr<Connection> conn = TestDatabase::Get().Connect();
  ASSERT_TRUE(conn.ok()) << conn.status();
  absl::StatusOr<Result> result = conn->Exec("SELECT $1::int + 1, $2::text", {Param::Text("41"), Param::Null()});
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_EQ(result->GetInt64(0, 0), 42);
  EXPECT_TRUE(result->IsNull(0, 1));
}

TEST(Connection, BinaryParametersKeepEveryByte) {
  absl::StatusOr<Connection> conn = TestDatabase::Get().Connect();
  ASSERT_TRUE(conn.ok());
  const std::string bytes("\x00\x01'\\\xff", 5);
  absl::StatusOr<Result> result = conn->Exec("SELECT length($1::bytea), encode($1::bytea, 'hex')", {Param::Bytes(bytes)});
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_EQ(result->GetInt64(0, 0), 5);
  EXPECT_EQ(result->Get(0, 1), "0001275cff");
}

TEST(Connection, MapsErrorsToCodes) {
  absl::StatusOr<Connection> conn = TestDatabase::Get().Connect();
  ASSERT_TRUE(conn.ok());
  EXPECT_EQ(conn->Exec("SELECT * FROM no_such_table").status().code(), absl::StatusCode::kInternal);
  ASSERT_TRUE(conn->ExecScript("CREATE TEMP TABLE t (k int PRIMARY KEY); INSERT INTO t VALUES (1)").ok());
  EXPECT_EQ(conn->Exec("INSERT INTO t VALUES (1)").status().code(), absl::StatusCode::kAlreadyExists);
  ASSERT_TRUE(conn->ExecScript("SET statement_timeout = 50").ok());
  EXPECT_EQ(conn->Exec("SELECT pg_sleep(1)").status().code(), absl::StatusCode::kDeadlineExceeded);
  EXPECT_EQ(Connection::Open("host=/nonexistent port=1").status().code(), absl::StatusCode::kUnavailable);
}

// A statement is prepared once per connection; a moved connection keeps what it prepared, a
// new connection prepares again.
TEST(Connection, PreparesAStatementOncePerConnection) {
  absl::StatusOr<Connection> conn = TestDatabase::Get().Connect();
  ASSERT_TRUE(conn.ok()) << conn.status();
  const std::string sql = "SELECT $1::int * 2";
  ASSERT_TRUE(conn->EnsurePrepared("double", sql, 1).ok());
  // Preparing the name again on the server would fail (42P05): this must not reach it.
  ASSERT_TRUE(conn->EnsurePrepared("double", sql, 1).ok());
  Connection moved = std::move(*conn);
  ASSERT_TRUE(moved.EnsurePrepared("double", sql, 1).ok());
  const char* values[] = {"21"};
  PGresult* result = PQexecPrepared(moved.raw(), "double", 1, values, nullptr, nullptr, 0);
  ASSERT_EQ(PQresultStatus(result), PGRES_TUPLES_OK);
  EXPECT_STREQ(PQgetvalue(result, 0, 0), "42");
  PQclear(result);
  absl::StatusOr<Result> listed = moved.Exec("SELECT count(*) FROM pg_prepared_statements WHERE name = 'double'");
  ASSERT_TRUE(listed.ok());
  EXPECT_EQ(listed->GetInt64(0, 0), 1);

  absl::StatusOr<Connection> other = TestDatabase::Get().Connect();
  ASSERT_TRUE(other.ok());
  EXPECT_TRUE(other->EnsurePrepared("double", sql, 1).ok());
  const absl::Status bad = other->EnsurePrepared("broken", "SELEC 1", 0);
  EXPECT_EQ(bad.code(), absl::StatusCode::kInternal);
  EXPECT_TRUE(absl::StrContains(bad.message(), "preparing broken failed")) << bad;
  // A failed preparation is not remembered: the name is still free.
  EXPECT_TRUE(other->EnsurePrepared("broken", "SELECT 1", 0).ok());
  // A name stands for one statement: other SQL under it is refused, not run as the old one.
  const absl::Status reused = other->EnsurePrepared("double", "SELECT $1::int * 3", 1);
  EXPECT_EQ(reused.code(), absl::StatusCode::kInternal);
  EXPECT_TRUE(absl::StrContains(reused.message(), "double")) << reused;
}

TEST(Connection, ExecutesPreparedStatementsWithTextOrBinaryResults) {
  absl::StatusOr<Connection> conn = TestDatabase::Get().Connect();
  ASSERT_TRUE(conn.ok()) << conn.status();
  const std::string sql = "SELECT $1::int * 2, decode($2, 'hex')";
  absl::StatusOr<Result> text = conn->ExecPrepared("pair", sql, {Param::Text("21"), Param::Text("00ff")});
  ASSERT_TRUE(text.ok()) << text.status();
  EXPECT_EQ(text->Get(0, 0), "42");
  EXPECT_EQ(text->Get(0, 1), "\\x00ff");
  // Binary: the bytea comes as its two bytes.
  absl::StatusOr<Result> binary =
      conn->ExecPrepared("pair", sql, {Param::Text("21"), Param::Text("00ff")}, /*binary_results=*/true);
  ASSERT_TRUE(binary.ok()) << binary.status();
  EXPECT_EQ(binary->Get(0, 1), std::string("\x00\xff", 2));
  // Errors map as Exec's do, named by the statement; the statement stays usable.
  const absl::Status bad = conn->ExecPrepared("pair", sql, {Param::Text("x"), Param::Text("00")}).status();
  EXPECT_EQ(bad.code(), absl::StatusCode::kInternal);
  EXPECT_TRUE(absl::StrContains(bad.message(), "pair failed")) << bad;
  EXPECT_TRUE(conn->ExecPrepared("pair", sql, {Param::Text("1"), Param::Text("00")}).ok());
}

TEST(Connection, HasNetworkTimeoutsThatTheConninfoOverrides) {
  absl::StatusOr<Connection> conn = Connection::Open(TestDatabase::Get().conninfo());
  ASSERT_TRUE(conn.ok()) << conn.status();
  EXPECT_EQ(conn->Option("connect_timeout"), "10");
  EXPECT_EQ(conn->Option("keepalives_idle"), "10");
  EXPECT_EQ(conn->Option("tcp_user_timeout"), "20000");
  EXPECT_FALSE(conn->Option("no_such_option").has_value());

  const std::string base = TestDatabase::Get().conninfo();
  const bool url = base.rfind("postgres", 0) == 0;
  const std::string own = url ? base + (base.find('?') == std::string::npos ? "?" : "&") + "keepalives_idle=42"
                              : base + " keepalives_idle=42";
  absl::StatusOr<Connection> overridden = Connection::Open(own);
  ASSERT_TRUE(overridden.ok()) << overridden.status();
  EXPECT_EQ(overridden->Option("keepalives_idle"), "42");
  EXPECT_EQ(overridden->Option("keepalives_count"), "3");
}

// The server's own settings (pg_settings, in its base units) for this connection.
std::string ServerSetting(Connection& conn, const std::string& name, const std::string& column = "setting") {
  absl::StatusOr<Result> r =
      conn.Exec(absl::StrCat("SELECT ", column, " FROM pg_settings WHERE name = $1"), {Param::Text(name)});
  return r.ok() && r->rows() == 1 ? std::string(r->Get(0, 0)) : "?";
}
// Where it comes from: "default", or "session" once SET.
std::string SettingSource(Connection& conn, const std::string& name) { return ServerSetting(conn, name, "source"); }

TEST(Connection, GivesTheServerItsKeepalivesOverTcp) {
  EmbeddedPostgis::Options options;
  options.listen_tcp = true;
  absl::StatusOr<std::unique_ptr<EmbeddedPostgis>> pg = EmbeddedPostgis::Start(options);
  ASSERT_TRUE(pg.ok()) << pg.status();
  ASSERT_FALSE((*pg)->tcp_conninfo().empty());

  absl::StatusOr<Connection> conn = Connection::Open((*pg)->tcp_conninfo());
  ASSERT_TRUE(conn.ok()) << conn.status();
  EXPECT_EQ(ServerSetting(*conn, "tcp_keepalives_idle"), "10");
  EXPECT_EQ(ServerSetting(*conn, "tcp_keepalives_interval"), "5");
  EXPECT_EQ(ServerSetting(*conn, "tcp_keepalives_count"), "3");
  EXPECT_EQ(ServerSetting(*conn, "tcp_user_timeout"), "20000");
  EXPECT_EQ(SettingSource(*conn, "tcp_keepalives_idle"), "session");

  // The conninfo's own values reach the server too; without keepalives the kernel's stay.
  absl::StatusOr<Connection> own = Connection::Open((*pg)->tcp_conninfo() + " keepalives_idle=42 tcp_user_timeout=7000");
  ASSERT_TRUE(own.ok()) << own.status();
  EXPECT_EQ(ServerSetting(*own, "tcp_keepalives_idle"), "42");
  EXPECT_EQ(ServerSetting(*own, "tcp_user_timeout"), "7000");
  absl::StatusOr<Connection> off = Connection::Open((*pg)->tcp_conninfo() + " keepalives=0");
  ASSERT_TRUE(off.ok()) << off.status();
  EXPECT_EQ(SettingSource(*off, "tcp_keepalives_idle"), "default");
  EXPECT_EQ(ServerSetting(*off, "tcp_user_timeout"), "20000");

  // The Unix socket of the same server has nothing to set.
  absl::StatusOr<Connection> local = Connection::Open((*pg)->conninfo());
  ASSERT_TRUE(local.ok()) << local.status();
  EXPECT_EQ(SettingSource(*local, "tcp_keepalives_idle"), "default");
  EXPECT_EQ(SettingSource(*local, "tcp_user_timeout"), "default");
}

TEST(Connection, ReceivesNotifications) {
  absl::StatusOr<Connection> listener = TestDatabase::Get().Connect();
  absl::StatusOr<Connection> sender = TestDatabase::Get().Connect();
  ASSERT_TRUE(listener.ok() && sender.ok());
  ASSERT_TRUE(listener->ExecScript("LISTEN semedge_test").ok());
  ASSERT_TRUE(sender->ExecScript("NOTIFY semedge_test, 'hello'").ok());
  auto notifications = listener->WaitForNotifications(std::chrono::seconds(5));
  ASSERT_TRUE(notifications.ok());
  ASSERT_EQ(notifications->size(), 1u);
  EXPECT_EQ((*notifications)[0].first, "semedge_test");
  EXPECT_EQ((*notifications)[0].second, "hello");
}

TEST(ConnectionPool, ReusesAndBoundsConnections) {
  ConnectionPool pool(TestDatabase::Get().conninfo(), 2);
  {
    auto a = pool.Acquire();
    auto b = pool.Acquire();
    ASSERT_TRUE(a.ok() && b.ok());
    EXPECT_EQ(pool.Acquire(std::chrono::milliseconds(50)).status().code(),
              absl::StatusCode::kResourceExhausted);
  }
  auto c = pool.Acquire();
  ASSERT_TRUE(c.ok());
  EXPECT_TRUE((*c)->Exec("SELECT 1").ok());
}

TEST(ConnectionPool, ReportsAnUnreachableDatabase) {
  ConnectionPool pool("host=/nonexistent port=1 connect_timeout=1", 2);
  EXPECT_EQ(pool.Acquire().status().code(), absl::StatusCode::kUnavailable);
}

}  // namespace
}  // namespace semedge::db
