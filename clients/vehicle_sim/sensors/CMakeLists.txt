semedge_add_library(
  NAME sim_sensors
  SRCS
    label_renderer.cc
    landmark_observer.cc
    pinhole.cc
    polygon_raster.cc
  PUBLIC_LINK
    semedge::geo
    semedge::sim_world
    semedge::submap
    Eigen3::Eigen
    OpenCV::opencv
    absl::status
    absl::statusor
    absl::strings
)

semedge_add_test(
  NAME sim_sensors_test
  SRCS
    label_renderer_test.cc
    landmark_observer_test.cc
    pinhole_test.cc
    polygon_raster_test.cc
  LINK
    semedge::sim_sensors
    # The renderer is checked on the shared OSM extract too (skipped where it is absent).
    semedge::sim_shared_extract
)
