semedge_add_library(NAME geo
  SRCS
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
semedge_add_test(NAME geo_test SRCS local_frame_test.cc tile_math_test.cc LINK semedge::geo)
