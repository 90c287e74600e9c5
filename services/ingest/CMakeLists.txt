semedge_add_library(NAME ingest_core
  SRCS
    ingest_core.cc
  PUBLIC_LINK
    semedge::db
    semedge::submap
    spdlog::spdlog
  PRIVATE_LINK
    semedge::util
)

semedge_add_library(NAME ingest_grpc
  SRCS
    ingest_service.cc
    rate_limiter.cc
  PUBLIC_LINK
    semedge::auth
    semedge::ingest_core
    semedge::proto
    gRPC::grpc++
  PRIVATE_LINK
    gRPC::grpc++_reflection
)

semedge_add_executable(NAME semedge-ingest
  SRCS main.cc
  LINK
    semedge::ingest_grpc
    semedge::db
    semedge::util
    absl::flags
    absl::flags_parse
    absl::flags_usage
)

semedge_add_test(NAME ingest_core_test
  SRCS ingest_core_test.cc
  LINK
    semedge::ingest_core
    semedge::db_testing
    semedge::util
)

semedge_add_test(NAME rate_limiter_test
  SRCS rate_limiter_test.cc
  LINK
    semedge::ingest_grpc
)
