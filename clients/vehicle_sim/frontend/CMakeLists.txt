semedge_add_library(NAME sim_frontend
  SRCS
    ground_motion.cc
    submap_estimator.cc
  PUBLIC_LINK
    semedge::slam
    semedge::submap
    semedge::geo
    Eigen3::Eigen
    absl::status
    absl::statusor
    absl::strings
  PRIVATE_LINK
    Ceres::ceres
    absl::str_format
)
semedge_add_test(NAME sim_frontend_test
  SRCS
    ground_motion_test.cc
    submap_estimator_test.cc
  LINK
    semedge::sim_frontend
  TIMEOUT 120
)
