#pragma once

#include <string>
#include <string_view>

#include "absl/status/statusor.h"

namespace semedge::auth {

// Vehicle bearer tokens: "sv1.<vehicle_id>.<hex HMAC-SHA256(secret, "sv1." + vehicle_id)>".
// Stateless: any service holding the secret verifies a token without a lookup; rotating the
// secret revokes every token.
//
//   TokenAuthority authority(secret);
//   std::string token = authority.Issue("car-17");
//   absl::StatusOr<std::string> vehicle = authority.Verify(token);  // "car-17"
class TokenAuthority {
 public:
  // `secret` should be at least 16 bytes of randomness.
  explicit TokenAuthority(std::string secret);

  std::string Issue(std::string_view vehicle_id) const;

  // The vehicle id the token was issued to; UNAUTHENTICATED when malformed or not signed
  // with this secret.
  absl::StatusOr<std::string> Verify(std::string_view token) const;

 private:
  std::string secret_;
};

// Reads a secret from a file (trailing whitespace removed); fails where it is missing or
// shorter than 16 bytes.
absl::StatusOr<std::string> ReadSecretFile(const std::string& path);

}  // namespace semedge::auth
