semedge_add_test(NAME ingest_grpc_test
  SRCS ingest_grpc_test.cc
  LINK
    semedge::ingest_grpc
    semedge::uploader
    semedge::db_testing
    semedge::util
    Threads::Threads
  TIMEOUT 600
)
