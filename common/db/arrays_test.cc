#include "common/db/arrays.h"

#include <cmath>
#include <limits>

#include <gtest/gtest.h>

#include "common/db/connection.h"
#include "common/db/test_database.h"

namespace semedge::db {
namespace {

using testing::TestDatabase;

TEST(ArrayLiteral, FormatsEachKind) {
  EXPECT_EQ(ArrayLiteral(std::vector<int64_t>{}), "{}");
  EXPECT_EQ(ArrayLiteral(std::vector<int64_t>{1, -2, 3}), "{1,-2,3}");
  EXPECT_EQ(ArrayLiteral(std::vector<double>{0.5, -2.0}), "{0.5,-2}");
  EXPECT_EQ(ArrayLiteral(std::vector<std::string>{"a", "b\"c\\"}), "{\"a\",\"b\\\"c\\\\\"}");
}

// The database reads back exactly what was written: texts with the characters that array
// syntax gives meaning to, and doubles to the last bit.
TEST(ArrayLiteral, RoundTripsThroughPostgres) {
  absl::StatusOr<Connection> conn = TestDatabase::Get().Connect();
  ASSERT_TRUE(conn.ok()) << conn.status();
  const std::vector<std::string> texts = {"plain", "with,comma", "{brace}", "NULL", "", "quote\"",
                                          "back\\slash", " spaced ", "Ünïcode"};
  absl::StatusOr<Result> rows = conn->Exec("SELECT t FROM unnest($1::text[]) WITH ORDINALITY AS u(t, i) ORDER BY i",
                                           {Param::Text(ArrayLiteral(texts))});
  ASSERT_TRUE(rows.ok()) << rows.status();
  ASSERT_EQ(rows->rows(), static_cast<int>(texts.size()));
  for (int r = 0; r < rows->rows(); ++r) {
    EXPECT_FALSE(rows->IsNull(r, 0)) << r;
    EXPECT_EQ(std::string(rows->Get(r, 0)), texts[r]);
  }

  const std::vector<double> values = {0.1, 1.0 / 3.0, 9.5211234567890123, -1e-300,
                                      std::numeric_limits<double>::infinity(), std::nan("")};
  rows = conn->Exec("SELECT v::text FROM unnest($1::float8[]) WITH ORDINALITY AS u(v, i) ORDER BY i",
                    {Param::Text(ArrayLiteral(values))});
  ASSERT_TRUE(rows.ok()) << rows.status();
  ASSERT_EQ(rows->rows(), static_cast<int>(values.size()));
  for (int r = 0; r < 4; ++r) EXPECT_EQ(std::stod(std::string(rows->Get(r, 0))), values[r]) << r;
  EXPECT_EQ(std::string(rows->Get(4, 0)), "Infinity");
  EXPECT_EQ(std::string(rows->Get(5, 0)), "NaN");
}

}  // namespace
}  // namespace semedge::db
