#pragma once

#include <string>
#include <string_view>

#include "absl/status/statusor.h"

namespace semedge::tiles {

// gzip (RFC 1952) encoding of `data`; `level` 1 (fast) to 9 (small).
std::string GzipCompress(std::string_view data, int level = 6);

// The inverse, for tests and clients; DATA_LOSS on a corrupt stream.
absl::StatusOr<std::string> GzipDecompress(std::string_view data);

// True when an Accept-Encoding header value admits gzip (a q=0 entry refuses it).
bool AcceptsGzip(std::string_view accept_encoding);

}  // namespace semedge::tiles
