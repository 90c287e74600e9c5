semedge_add_test(NAME eval_scenario_test
  SRCS eval_scenario_test.cc
  LINK semedge::eval_scenario
  TIMEOUT 600
)
target_compile_definitions(eval_scenario_test PRIVATE SEMEDGE_BIN_DIR="${CMAKE_BINARY_DIR}/bin")
# The services it starts.
add_dependencies(eval_scenario_test semedge-ingest semedge-merge semedge-reconstruct semedge-tiles)

# Our ATE against evo's (PyPI); skipped (77) where evo cannot be installed.
add_test(NAME tests/eval/evo_agreement_test
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/evo_agreement_test.sh ${CMAKE_BINARY_DIR}/bin ${CMAKE_BINARY_DIR}/evo)
set_tests_properties(tests/eval/evo_agreement_test PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 900)
