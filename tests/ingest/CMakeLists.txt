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
semedge_add_test(NAME malformed_upload_test
  SRCS malformed_upload_test.cc
  LINK
    semedge::ingest_grpc
    semedge::db_testing
    semedge::util
  TIMEOUT 600
)
