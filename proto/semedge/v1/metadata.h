// gRPC metadata of the semedge contract that the .proto files cannot declare.

#pragma once

namespace semedge::v1 {

// Trailing metadata of a RESOURCE_EXHAUSTED answer: how long the caller should wait before
// it tries again, milliseconds (decimal). Absent: back off as usual.
inline constexpr char kRetryAfterMsMetadata[] = "retry-after-ms";

}  // namespace semedge::v1
