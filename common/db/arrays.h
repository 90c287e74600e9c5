#pragma once

// PostgreSQL array literals, for passing many values as one text parameter that the query
// casts and unnests:
//
//   conn.Exec("INSERT INTO t (id, value) SELECT * FROM unnest($1::text[], $2::float8[])",
//             {Param::Text(ArrayLiteral(ids)), Param::Text(ArrayLiteral(values))});

#include <cstdint>
#include <string>
#include <vector>

namespace semedge::db {

// "{1,2,3}".
std::string ArrayLiteral(const std::vector<int64_t>& values);

// "{0.1,2.5}", each value with the digits that round-trip a double exactly; non-finite values
// become NaN, Infinity or -Infinity.
std::string ArrayLiteral(const std::vector<double>& values);

// "{"a","b \"q\""}": every element quoted, backslashes and quotes escaped, so that any text
// (commas, braces, the word NULL) arrives as written. Texts must not contain NUL bytes
// (PostgreSQL text cannot hold them).
std::string ArrayLiteral(const std::vector<std::string>& values);

}  // namespace semedge::db
