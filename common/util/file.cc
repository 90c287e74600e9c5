#include "common/util/file.h"

#include <fstream>
#include <sstream>

#include "absl/strings/str_cat.h"

namespace semedge::util {

absl::StatusOr<std::string> ReadFileToString(const std::string& path) {
  std::ifstream file(path, std::ios::binary);
  if (!file) return absl::NotFoundError(absl::StrCat(path, ": cannot open"));
  std::stringstream content;
  content << file.rdbuf();
  if (file.bad()) return absl::DataLossError(absl::StrCat(path, ": read failed"));
  return content.str();
}

}  // namespace semedge::util
