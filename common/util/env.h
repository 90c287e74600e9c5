#pragma once

// Configuration of the programs: a flag wins, then an environment variable, then a default.

#include <cstdlib>
#include <string>

namespace semedge::util {

//   const std::string url = FlagOrEnv(absl::GetFlag(FLAGS_db_url), "SEMEDGE_DB_URL", "");
inline std::string FlagOrEnv(const std::string& flag, const char* env, const std::string& fallback) {
  if (!flag.empty()) return flag;
  const char* value = std::getenv(env);
  return value != nullptr && value[0] != '\0' ? value : fallback;
}

}  // namespace semedge::util
