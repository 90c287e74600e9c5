semedge_add_library(
  NAME sim_contours
  SRCS
    contour_extractor.cc
  PUBLIC_LINK
    semedge::submap
    semedge::sim_sensors
    Eigen3::Eigen
    OpenCV::opencv
    absl::status
    absl::statusor
    absl::strings
  PRIVATE_LINK
    absl::str_format
)

semedge_add_test(
  NAME sim_contours_test
  SRCS
    contour_extractor_test.cc
    rendered_marking_test.cc
  LINK
    semedge::sim_contours
)
