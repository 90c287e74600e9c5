#pragma once

// Configuration of the programs: a flag wins, then an environment variable, then a default.

#include <cstdlib>
#include <cstring>
#include <string>

namespace semedge::util {

//   const std::string url = FlagOrEnv(absl::GetFlag(FLAGS_db_url), "SEMEDGE_DB_URL", "");
inline std::string FlagOrEnv(const std::string& flag, const char* env, const std::string& fallback) {
  if (!flag.empty()) return flag;
  const char* value = std::getenv(env);
  return value != nullptr && value[0] != '\0' ? value : fallback;
}

// Lets a flag be spelt with dashes as well (`--km-per-session 2` for `--km_per_session 2`):
// rewrites the name part of every `--long-flag[=value]` argument in place, before
// absl::ParseCommandLine; values and positional arguments stay as they are.
inline void AcceptDashedFlags(int argc, char** argv) {
  for (int i = 1; i < argc; ++i) {
    char* arg = argv[i];
    if (std::strcmp(arg, "--") == 0) return;  // the rest is positional
    if (std::strncmp(arg, "--", 2) != 0) continue;
    for (char* c = arg + 2; *c != '\0' && *c != '='; ++c) {
      if (*c == '-') *c = '_';
    }
  }
}

}  // namespace semedge::util
