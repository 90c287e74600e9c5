add_subdirectory(ingest)
if(TARGET semedge_sim_app)
  add_subdirectory(vehicle_sim)
endif()
if(TARGET semedge_eval_scenario)
  add_subdirectory(eval)
endif()

# The compose stack built from offline images; skipped (exit 77) without a Docker engine.
add_test(NAME tests/compose/smoke_test
  COMMAND bash ${PROJECT_SOURCE_DIR}/tests/compose/smoke_test.sh ${CMAKE_BINARY_DIR}
  WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
set_tests_properties(tests/compose/smoke_test PROPERTIES
  SKIP_RETURN_CODE 77 TIMEOUT 1800 LABELS docker RUN_SERIAL TRUE)
