semedge_add_library(NAME geo
  SRCS
    douglas_peucker.cc
    local_frame.cc
    tile_math.cc
  PUBLIC_LINK
    Eigen3::Eigen
    absl::status
    absl::statusor
    absl::strings
  PRIVATE_LINK
    PkgConfig::GEOGRAPHICLIB
)
semedge_add_test(NAME geo_test SRCS douglas_peucker_test.cc local_frame_test.cc tile_math_test.cc LINK semedge::geo)
