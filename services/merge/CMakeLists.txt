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

# Simulated recordings for the tests.
semedge_add_library(NAME merge_test_util
  SRCS
    merge_test_util.cc
  PUBLIC_LINK
    semedge::merge_core
    semedge::sim_app
    semedge::submap
)

semedge_add_executable(NAME dev_seed_search SRCS dev_seed_search.cc LINK semedge::sim_app)
semedge_add_executable(NAME dev_stats SRCS dev_stats.cc LINK semedge::merge_test_util)
semedge_add_executable(NAME dev_eval SRCS dev_eval.cc LINK semedge::merge_test_util)
