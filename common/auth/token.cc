#include "common/auth/token.h"

#include "absl/strings/str_cat.h"
#include "common/util/file.h"
#include "common/util/hex.h"
#include "common/util/sha256.h"

namespace semedge::auth {
namespace {

constexpr std::string_view kPrefix = "sv1.";

}  // namespace

TokenAuthority::TokenAuthority(std::string secret) : secret_(std::move(secret)) {}

std::string TokenAuthority::Issue(std::string_view vehicle_id) const {
  const std::string payload = std::string(kPrefix) + std::string(vehicle_id);
  return payload + "." + util::ToHex(util::HmacSha256(secret_, payload));
}

absl::StatusOr<std::string> TokenAuthority::Verify(std::string_view token) const {
  if (token.substr(0, kPrefix.size()) != kPrefix) {
    return absl::UnauthenticatedError("token: unknown format");
  }
  const size_t dot = token.rfind('.');
  if (dot <= kPrefix.size()) return absl::UnauthenticatedError("token: no vehicle id");
  const std::string_view payload = token.substr(0, dot);
  const std::string_view signature = token.substr(dot + 1);
  const std::string expected = util::ToHex(util::HmacSha256(secret_, payload));
  if (!util::ConstantTimeEquals(signature, expected)) {
    return absl::UnauthenticatedError("token: bad signature");
  }
  return std::string(payload.substr(kPrefix.size()));
}

absl::StatusOr<std::string> ReadSecretFile(const std::string& path) {
  absl::StatusOr<std::string> secret = util::ReadFileToString(path);
  if (!secret.ok()) return absl::NotFoundError(absl::StrCat("secret file ", secret.status().message()));
  while (!secret->empty() && (secret->back() == '\n' || secret->back() == '\r' ||
                              secret->back() == ' ' || secret->back() == '\t')) {
    secret->pop_back();
  }
  if (secret->size() < 16) {
    return absl::InvalidArgumentError(
        absl::StrCat("secret file ", path, ": ", secret->size(), " bytes, need at least 16"));
  }
  return secret;
}

}  // namespace semedge::auth
