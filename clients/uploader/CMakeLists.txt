semedge_add_library(NAME uploader
  SRCS
    uploader.cc
  PUBLIC_LINK
    semedge::proto
    gRPC::grpc++
    absl::status
    absl::statusor
    absl::strings
  PRIVATE_LINK
    semedge::util
)
