# Small helpers in the manner of COLMAP's COLMAP_ADD_LIBRARY / COLMAP_ADD_TEST.

set(SEMEDGE_WARNING_FLAGS -Wall -Wextra)

# semedge_add_library(NAME name SRCS a.cc b.cc [PUBLIC_LINK ...] [PRIVATE_LINK ...])
# Defines target semedge_<name> with alias semedge::<name>.
function(semedge_add_library)
  cmake_parse_arguments(ARG "" "NAME" "SRCS;PUBLIC_LINK;PRIVATE_LINK" ${ARGN})
  set(target semedge_${ARG_NAME})
  add_library(${target} STATIC ${ARG_SRCS})
  add_library(semedge::${ARG_NAME} ALIAS ${target})
  target_include_directories(${target} PUBLIC ${PROJECT_SOURCE_DIR})
  target_compile_options(${target} PRIVATE ${SEMEDGE_WARNING_FLAGS})
  target_link_libraries(${target} PUBLIC ${ARG_PUBLIC_LINK} PRIVATE ${ARG_PRIVATE_LINK})
endfunction()

# semedge_add_executable(NAME semedge-foo SRCS main.cc LINK ...)
function(semedge_add_executable)
  cmake_parse_arguments(ARG "" "NAME" "SRCS;LINK" ${ARGN})
  add_executable(${ARG_NAME} ${ARG_SRCS})
  target_compile_options(${ARG_NAME} PRIVATE ${SEMEDGE_WARNING_FLAGS})
  target_link_libraries(${ARG_NAME} PRIVATE ${ARG_LINK})
endfunction()

# semedge_add_test(NAME foo_test SRCS foo_test.cc LINK ... [LABELS ...] [TIMEOUT s])
# The ctest name is <folder>/<test>, folder relative to the source root.
function(semedge_add_test)
  cmake_parse_arguments(ARG "" "NAME;TIMEOUT" "SRCS;LINK;LABELS" ${ARGN})
  add_executable(${ARG_NAME} ${ARG_SRCS})
  set_target_properties(${ARG_NAME} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)
  target_compile_options(${ARG_NAME} PRIVATE ${SEMEDGE_WARNING_FLAGS})
  target_link_libraries(${ARG_NAME} PRIVATE ${ARG_LINK} GTest::gtest GTest::gtest_main GTest::gmock)
  file(RELATIVE_PATH folder ${PROJECT_SOURCE_DIR} ${CMAKE_CURRENT_SOURCE_DIR})
  add_test(NAME ${folder}/${ARG_NAME} COMMAND ${ARG_NAME})
  if(NOT ARG_TIMEOUT)
    set(ARG_TIMEOUT 300)
  endif()
  set_tests_properties(${folder}/${ARG_NAME} PROPERTIES TIMEOUT ${ARG_TIMEOUT} LABELS "${ARG_LABELS}")
endfunction()
