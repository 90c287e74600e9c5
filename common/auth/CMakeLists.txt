semedge_add_library(NAME auth
  SRCS
    tls.cc
    token.cc
  PUBLIC_LINK
    semedge::util
    absl::status
    absl::statusor
    gRPC::grpc++
)
semedge_add_test(NAME token_test SRCS token_test.cc LINK semedge::auth)
