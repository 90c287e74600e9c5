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
# The whole stack: a replayed fleet against a native run of the same programs (fleet_test),
# then PostGIS restarted during uploads and workers killed during jobs (fault_test), workers cut
# off the network during jobs (partition_test). About 1.5, 2 and 1.5 minutes on two cores once
# the images exist (4 to 5 under a parallel build); the timeout
# leaves room for a first image build (debootstrap, several minutes).
foreach(compose_test fleet_test fault_test partition_test)
  add_test(NAME tests/compose/${compose_test}
    COMMAND bash ${PROJECT_SOURCE_DIR}/tests/compose/${compose_test}.sh ${CMAKE_BINARY_DIR}
    WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
  set_tests_properties(tests/compose/${compose_test} PROPERTIES
    SKIP_RETURN_CODE 77 TIMEOUT 1500 LABELS docker RUN_SERIAL TRUE)
endforeach()

# A minute of libFuzzer on the ingest's submap decode and validation under ASan and UBSan
# (scripts/fuzz.sh: its own clang-14 build in build-fuzz, about 2 minutes from scratch on two
# cores). Fails on any crash, sanitizer report, leak, timeout or out-of-memory; the findings
# stay in build/fuzz. Skipped (exit 77) without clang-14 when not root.
add_test(NAME tests/fuzz/submap_fuzz_short
  COMMAND bash ${PROJECT_SOURCE_DIR}/scripts/fuzz.sh --seconds 60 --out ${CMAKE_BINARY_DIR}/fuzz
  WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
set_tests_properties(tests/fuzz/submap_fuzz_short PROPERTIES
  SKIP_RETURN_CODE 77 TIMEOUT 1200 LABELS fuzz RUN_SERIAL TRUE)
