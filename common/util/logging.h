#pragma once

#include <memory>
#include <string>

#include "spdlog/spdlog.h"

namespace semedge::util {

// Makes the named logger of a program (called once, in main) writing key=value lines to
// stderr, e.g. `2026-12-12T10:00:00.123Z info ingest upload_stored submap_id=a bytes=12`.
// `level` is one of spdlog's names: trace, debug, info, warn, error.
std::shared_ptr<spdlog::logger> MakeServiceLogger(const std::string& name,
                                                  const std::string& level);

// A logger that drops everything, for libraries used without one.
std::shared_ptr<spdlog::logger> NullLogger();

}  // namespace semedge::util
