#pragma once

#include <memory>
#include <string>

#include "absl/strings/string_view.h"
#include "spdlog/spdlog.h"

// Abseil's string_view (its own type in Debian's build) formats like a string in log lines.
template <>
struct fmt::formatter<absl::string_view> : fmt::formatter<fmt::string_view> {
  template <typename FormatContext>
  auto format(absl::string_view value, FormatContext& context) const {
    return fmt::formatter<fmt::string_view>::format(fmt::string_view(value.data(), value.size()), context);
  }
};

namespace semedge::util {

// Makes the named logger of a program (called once, in main) writing key=value lines to
// stderr, e.g. `2026-12-12T10:00:00.123Z info ingest upload_stored submap_id=a bytes=12`.
// `level` is one of spdlog's names: trace, debug, info, warn, error.
std::shared_ptr<spdlog::logger> MakeServiceLogger(const std::string& name,
                                                  const std::string& level);

// A logger that drops everything, for libraries used without one.
std::shared_ptr<spdlog::logger> NullLogger();

}  // namespace semedge::util
