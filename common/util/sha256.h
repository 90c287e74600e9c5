#pragma once

#include <string>
#include <string_view>

namespace semedge::util {

// SHA-256 of `data` as 64 lowercase hex digits.
std::string Sha256Hex(std::string_view data);

// HMAC-SHA256 of `message` under `key`, raw 32 bytes.
std::string HmacSha256(std::string_view key, std::string_view message);

// Comparison whose time does not depend on where the inputs differ.
bool ConstantTimeEquals(std::string_view a, std::string_view b);

}  // namespace semedge::util
