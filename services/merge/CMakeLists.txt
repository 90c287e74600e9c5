semedge_add_library(NAME merge_core
  SRCS
    descriptor_matcher.cc
    merge_core.cc
    tile_frame.cc
  PUBLIC_LINK
    semedge::geo
    semedge::slam
    semedge::submap
    Ceres::ceres
    Eigen3::Eigen
    absl::status
    absl::statusor
    absl::strings
  PRIVATE_LINK
    OpenCV::opencv
)

# Simulated drives for the tests, recorded with the vehicle simulator, with their truth.
semedge_add_library(NAME merge_testing
  SRCS merge_test_util.cc
  PUBLIC_LINK
    semedge::merge_core
    semedge::sim_app
    semedge::submap
)

semedge_add_test(NAME merge_core_test
  SRCS
    descriptor_matcher_test.cc
    merge_core_test.cc
    merge_cost_functors_test.cc
    tile_frame_test.cc
  LINK
    semedge::merge_testing
  TIMEOUT 120
)

# The worker's database side: the tile's submaps and poses, and the job handler.
semedge_add_library(NAME merge_worker
  SRCS
    tile_merger.cc
    tile_store.cc
  PUBLIC_LINK
    semedge::merge_core
    semedge::db
    semedge::jobs
    semedge::submap
    spdlog::spdlog
  PRIVATE_LINK
    semedge::util
    nlohmann_json::nlohmann_json
)

semedge_add_executable(NAME semedge-merge
  SRCS main.cc
  LINK
    semedge::merge_worker
    semedge::util
    absl::flags
    absl::flags_parse
    absl::flags_usage
)

# The worker tests' database side: recorded drives stored as uploads, jobs, killing workers.
semedge_add_library(NAME worker_testing
  SRCS worker_test_util.cc
  PUBLIC_LINK
    semedge::db
    semedge::geo
    semedge::eval_scenario
  PRIVATE_LINK
    semedge::ingest_core
    semedge::submap
    semedge::util
)

semedge_add_test(NAME tile_merger_test
  SRCS tile_merger_test.cc
  LINK
    semedge::merge_worker
    semedge::merge_testing
    semedge::worker_testing
    semedge::db_testing
    semedge::util
  TIMEOUT 300
)
target_compile_definitions(tile_merger_test PRIVATE SEMEDGE_BIN_DIR="${CMAKE_BINARY_DIR}/bin")
add_dependencies(tile_merger_test semedge-merge)
