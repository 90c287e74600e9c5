#pragma once

#include "absl/status/status.h"
#include "absl/status/statusor.h"

// Early returns for absl::Status / absl::StatusOr in the manner of Abseil's internal macros.
//
//   SEMEDGE_RETURN_IF_ERROR(conn.Exec("BEGIN"));
//   SEMEDGE_ASSIGN_OR_RETURN(Submap submap, Decode(bytes));

#define SEMEDGE_STATUS_CONCAT_INNER(a, b) a##b
#define SEMEDGE_STATUS_CONCAT(a, b) SEMEDGE_STATUS_CONCAT_INNER(a, b)

#define SEMEDGE_RETURN_IF_ERROR(expr)                 \
  do {                                                \
    if (absl::Status _status = (expr); !_status.ok()) \
      return _status;                                 \
  } while (false)

#define SEMEDGE_ASSIGN_OR_RETURN_IMPL(tmp, lhs, expr) \
  auto tmp = (expr);                                  \
  if (!tmp.ok()) return std::move(tmp).status();      \
  lhs = std::move(tmp).value()

#define SEMEDGE_ASSIGN_OR_RETURN(lhs, expr) \
  SEMEDGE_ASSIGN_OR_RETURN_IMPL(SEMEDGE_STATUS_CONCAT(_statusor_, __LINE__), lhs, expr)
