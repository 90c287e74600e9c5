#pragma once

#include <string>

#include "absl/status/statusor.h"

namespace semedge::util {

// The whole content of a file, bytes as they are; NOT_FOUND naming the path where it cannot
// be opened.
absl::StatusOr<std::string> ReadFileToString(const std::string& path);

}  // namespace semedge::util
