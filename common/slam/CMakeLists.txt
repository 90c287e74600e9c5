semedge_add_library(NAME slam
  SRCS
    pose_parameters.cc
    triangulation.cc
  PUBLIC_LINK
    semedge::geo
    Ceres::ceres
    Eigen3::Eigen
    absl::status
    absl::strings
)
semedge_add_test(NAME slam_test
  SRCS
    cost_functors_test.cc
    pose_parameters_test.cc
    triangulation_test.cc
  LINK
    semedge::slam
)
