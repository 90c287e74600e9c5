semedge_add_library(NAME slam
  SRCS
    cost_functors.cc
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
    SuiteSparse::cholmod
)
set(slam_test_srcs
  cost_functors_test.cc
  nested_dissection_test.cc
  pose_parameters_test.cc
  triangulation_test.cc
)
# Without OpenMP (the fuzz build) solves are plain ceres::Solve, and there is nothing to test.
if(TARGET OpenMP::OpenMP_CXX)
  target_link_libraries(semedge_slam PRIVATE OpenMP::OpenMP_CXX)
  list(APPEND slam_test_srcs solve_test.cc)
endif()
semedge_add_test(NAME slam_test
  SRCS ${slam_test_srcs}
  LINK
    semedge::slam
    $<TARGET_NAME_IF_EXISTS:OpenMP::OpenMP_CXX>
)
