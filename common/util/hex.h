#pragma once

#include <optional>
#include <string>
#include <string_view>

namespace semedge::util {

// Lowercase hexadecimal of arbitrary bytes.
std::string ToHex(std::string_view bytes);

// Inverse of ToHex (either case); nullopt for odd lengths or non-hex characters.
std::optional<std::string> FromHex(std::string_view hex);

}  // namespace semedge::util
