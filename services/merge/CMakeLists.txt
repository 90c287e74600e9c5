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

# merge_test_util.cc records simulated drives for the tests (vehicle simulator).
semedge_add_test(NAME merge_core_test
  SRCS
    descriptor_matcher_test.cc
    merge_core_test.cc
    merge_cost_functors_test.cc
    merge_test_util.cc
    tile_frame_test.cc
  LINK
    semedge::merge_core
    semedge::sim_app
    semedge::submap
  TIMEOUT 120
)
