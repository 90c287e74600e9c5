semedge_add_test(NAME replay_test
  SRCS replay_test.cc
  LINK
    semedge::sim_app
    semedge::ingest_grpc
    semedge::db_testing
    semedge::util
  TIMEOUT 300
)
semedge_add_test(NAME recorder_test
  SRCS recorder_test.cc
  LINK
    semedge::sim_app
    semedge::ingest_grpc
    semedge::db_testing
    semedge::util
  TIMEOUT 600
)
semedge_add_test(NAME ground_scale_study_test
  SRCS ground_scale_study_test.cc
  LINK
    semedge::sim_app
  TIMEOUT 300
)
