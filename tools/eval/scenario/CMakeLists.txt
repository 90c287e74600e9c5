# A program run as a child process with its log and peak memory (also used by benchmarks).
semedge_add_library(NAME service_process
  SRCS service_process.cc
  PUBLIC_LINK
    absl::status
    absl::statusor
  PRIVATE_LINK
    absl::strings
)

semedge_add_library(NAME eval_scenario
  SRCS
    plot.cc
    report.cc
    scenario.cc
    sweep.cc
  PUBLIC_LINK
    semedge::service_process
    semedge::eval_metrics
    semedge::sim_app
    semedge::sim_world
    nlohmann_json::nlohmann_json
    OpenCV::opencv
    Eigen3::Eigen
    absl::status
    absl::statusor
  PRIVATE_LINK
    semedge::db
    semedge::merge_worker
    semedge::reconstruct_worker
    semedge::proto
    semedge::submap
    semedge::geo
    semedge::uploader
    semedge::util
    absl::strings
    absl::str_format
)
