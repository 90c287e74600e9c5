semedge_add_library(NAME sim_app
  SRCS
    ground_scale_study.cc
    recorder.cc
    replay.cc
    world_spec.cc
  PUBLIC_LINK
    semedge::sim_world
    semedge::sim_drive
    semedge::sim_sensors
    semedge::sim_contours
    semedge::sim_frontend
    semedge::uploader
    semedge::submap
    nlohmann_json::nlohmann_json
  PRIVATE_LINK
    semedge::auth
)

semedge_add_executable(NAME semedge-vehicle-sim
  SRCS main.cc
  LINK
    semedge::sim_app
    semedge::auth
    absl::flags
    absl::flags_parse
    absl::flags_usage
)
