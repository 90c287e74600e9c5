semedge_add_library(NAME jobs
  SRCS
    job_queue.cc
    worker.cc
    worker_program.cc
  PUBLIC_LINK
    semedge::db
    semedge::geo
    absl::cord
    absl::status
    absl::statusor
    absl::strings
    spdlog::spdlog
    Threads::Threads
  PRIVATE_LINK
    semedge::util
)

semedge_add_test(NAME jobs_test
  SRCS
    job_queue_test.cc
    worker_test.cc
  LINK
    semedge::jobs
    semedge::db_testing
    semedge::util
  TIMEOUT 120
)
