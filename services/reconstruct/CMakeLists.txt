# Reconstruct worker core: ground mesh, lifting, fusion, refinement, clipping
# (../../shared/DESIGN.md "Reconstruct"). Transport-free; the worker program links it.
semedge_add_library(NAME reconstruct_core
  SRCS
    ground_mesh.cc
    reconstruct_core.cc
  PUBLIC_LINK
    semedge::geo
    semedge::merge_core
    semedge::submap
    Ceres::ceres
    Eigen3::Eigen
    absl::status
    absl::statusor
    absl::strings
  PRIVATE_LINK
    semedge::slam
    OpenCV::opencv
    absl::str_format
)

# The end-to-end tests record drives with the vehicle simulator through the merge tests'
# recording helper (services/merge/merge_test_util.cc) and score against the world's ground
# truth with the evaluation metrics.
semedge_add_library(NAME reconstruct_testing
  SRCS reconstruct_sim_util.cc
  PUBLIC_LINK
    semedge::reconstruct_core
    semedge::merge_testing
    semedge::eval_metrics
)

semedge_add_test(NAME reconstruct_core_test
  SRCS
    ground_mesh_test.cc
    reconstruct_core_test.cc
    reconstruct_sim_test.cc
    reconstruct_test_util.cc
    refine_cost_functors_test.cc
  LINK
    semedge::reconstruct_testing
    semedge::submap
  TIMEOUT 120
)

# The worker's database side: loading a tile's inputs, publishing its edges, the job handler.
semedge_add_library(NAME reconstruct_worker
  SRCS
    tile_publisher.cc
    tile_reconstructor.cc
  PUBLIC_LINK
    semedge::reconstruct_core
    semedge::merge_worker
    semedge::db
    semedge::jobs
    spdlog::spdlog
  PRIVATE_LINK
    semedge::submap
    semedge::util
)

semedge_add_executable(NAME semedge-reconstruct
  SRCS main.cc
  LINK
    semedge::reconstruct_worker
    semedge::util
    absl::flags
    absl::flags_parse
    absl::flags_usage
)

semedge_add_test(NAME tile_reconstructor_test
  SRCS tile_reconstructor_test.cc
  LINK
    semedge::reconstruct_worker
    semedge::merge_testing
    semedge::reconstruct_testing
    semedge::worker_testing
    semedge::db_testing
    semedge::util
  TIMEOUT 300
)
target_compile_definitions(tile_reconstructor_test PRIVATE SEMEDGE_BIN_DIR="${CMAKE_BINARY_DIR}/bin")
add_dependencies(tile_reconstructor_test semedge-reconstruct semedge-merge)
