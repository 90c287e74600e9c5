semedge_add_executable(NAME semedge-bench-ingest
  SRCS ingest_bench.cc
  LINK
    semedge::ingest_grpc
    semedge::uploader
    semedge::submap
    semedge::db
    semedge::util
    absl::flags
    absl::flags_parse
)
