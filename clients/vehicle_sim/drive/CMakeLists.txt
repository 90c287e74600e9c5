semedge_add_library(NAME sim_drive
  SRCS
    drive_simulator.cc
    sensor_models.cc
  PUBLIC_LINK
    semedge::sim_world
    semedge::geo
    semedge::submap
    absl::status
    absl::statusor
)
semedge_add_test(NAME sim_drive_test
  SRCS
    drive_simulator_test.cc
    sensor_models_test.cc
  LINK
    semedge::sim_drive
)
