add_subdirectory(metrics)
if(TARGET semedge_sim_app)
  add_subdirectory(scenario)
  semedge_add_executable(NAME semedge-eval
    SRCS main.cc
    LINK
      semedge::eval_scenario
      absl::flags
      absl::flags_parse
      absl::flags_usage
  )
endif()
