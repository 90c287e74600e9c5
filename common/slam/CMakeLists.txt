semedge_add_library(NAME slam
  SRCS
    nested_dissection.cc
    pose_parameters.cc
    solve.cc
    triangulation.cc
  PUBLIC_LINK
    semedge::geo
    Ceres::ceres
    Eigen3::Eigen
    absl::status
    absl::strings
  PRIVATE_LINK
    OpenMP::OpenMP_CXX
    SuiteSparse::cholmod
)
semedge_add_test(NAME slam_test
  SRCS
    cost_functors_test.cc
    nested_dissection_test.cc
    pose_parameters_test.cc
    solve_test.cc
    triangulation_test.cc
  LINK
    semedge::slam
    OpenMP::OpenMP_CXX
)
