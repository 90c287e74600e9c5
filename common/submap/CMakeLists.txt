semedge_add_library(NAME submap
  SRCS
    codec.cc
    streams.cc
    random_submap.cc
    range_coder.cc
    semantic_class.cc
    submap_geometry.cc
    validate.cc
  PUBLIC_LINK
    semedge::geo
    semedge::proto
    absl::status
    absl::statusor
    absl::strings
  PRIVATE_LINK
    PkgConfig::ZSTD
)
semedge_add_test(NAME submap_test
  SRCS
    codec_test.cc
    streams_test.cc
    range_coder_test.cc
    semantic_class_test.cc
    submap_geometry_test.cc
    validate_test.cc
  LINK
    semedge::submap
)
# Format version 2 predicts keypoints in floating point on the vehicle and on the server: no
# fused multiply-adds, so that both round alike whatever the target (proto/semedge/v1/submap.proto).
set_source_files_properties(codec.cc PROPERTIES COMPILE_OPTIONS -ffp-contract=off)
