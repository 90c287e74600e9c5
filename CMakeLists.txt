cmake_minimum_required(VERSION 3.22)
project(semedge LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE RelWithDebInfo)
endif()
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)

list(APPEND CMAKE_MODULE_PATH ${CMAKE_SOURCE_DIR}/cmake)
include(SemedgeHelpers)
include(SemedgeFuzz)

find_package(Threads REQUIRED)
find_package(Protobuf REQUIRED)
find_package(gRPC CONFIG REQUIRED)
find_package(absl CONFIG REQUIRED)
find_package(spdlog CONFIG REQUIRED)
find_package(fmt CONFIG REQUIRED)
find_package(GTest CONFIG REQUIRED)
find_package(PostgreSQL REQUIRED)
find_package(OpenSSL REQUIRED)
find_package(PkgConfig REQUIRED)
find_package(Eigen3 3.4 CONFIG REQUIRED)
find_package(Ceres REQUIRED)
# Debian's Ceres (and FindBLAS, which its FindSuiteSparse calls) names ATLAS's BLAS
# (libf77blas, libatlas) beside libblas. Loaded first, ATLAS then supplies the dense kernels of
# CHOLMOD's supernodal Cholesky (dgemm_, dsyrk_, dtrsm_), whatever Debian's alternatives choose
# for libblas.so.3; left out, they come from that choice: OpenBLAS's serial build, with
# scripts/setup.sh (README, "Merge, reconstruct, serving").
foreach(target Ceres::ceres BLAS::BLAS)
  if(TARGET ${target})
    get_target_property(SEMEDGE_LINK ${target} INTERFACE_LINK_LIBRARIES)
    list(FILTER SEMEDGE_LINK EXCLUDE REGEX "/lib(f77blas|atlas)\\.so$")
    set_target_properties(${target} PROPERTIES INTERFACE_LINK_LIBRARIES "${SEMEDGE_LINK}")
  endif()
endforeach()
find_package(nlohmann_json 3 CONFIG REQUIRED)
# Debian ships OpenCV's CMake config only with the all-modules package; the modules used
# here are found directly.
find_path(OPENCV_INCLUDE_DIR opencv2/core.hpp PATH_SUFFIXES opencv4 REQUIRED)
add_library(semedge_opencv INTERFACE)
target_include_directories(semedge_opencv INTERFACE ${OPENCV_INCLUDE_DIR})
foreach(module core imgproc imgcodecs calib3d)
  find_library(OPENCV_${module}_LIBRARY opencv_${module} REQUIRED)
  target_link_libraries(semedge_opencv INTERFACE ${OPENCV_${module}_LIBRARY})
endforeach()
add_library(OpenCV::opencv ALIAS semedge_opencv)
# CHOLMOD, the SuiteSparse Cholesky that Ceres solves large problems with: its nested
# dissection orders them (common/slam/nested_dissection.h).
find_path(CHOLMOD_INCLUDE_DIR cholmod.h PATH_SUFFIXES suitesparse REQUIRED)
find_library(CHOLMOD_LIBRARY cholmod REQUIRED)
add_library(semedge_cholmod INTERFACE)
target_include_directories(semedge_cholmod INTERFACE ${CHOLMOD_INCLUDE_DIR})
target_link_libraries(semedge_cholmod INTERFACE ${CHOLMOD_LIBRARY})
add_library(SuiteSparse::cholmod ALIAS semedge_cholmod)
# CHOLMOD's OpenMP threads are held to the solving thread (common/slam/solve.h). The fuzz
# build's clang has no OpenMP runtime here, and its targets solve nothing.
if(SEMEDGE_FUZZ)
  find_package(OpenMP COMPONENTS CXX)
else()
  find_package(OpenMP REQUIRED COMPONENTS CXX)
endif()
pkg_check_modules(ZSTD REQUIRED IMPORTED_TARGET libzstd)
pkg_check_modules(GEOGRAPHICLIB REQUIRED IMPORTED_TARGET geographiclib)

enable_testing()

# Layers point down only: proto -> common -> service cores -> adapters -> mains.
add_subdirectory(proto)
add_subdirectory(common)
add_subdirectory(clients)
add_subdirectory(services)
add_subdirectory(tools)
add_subdirectory(tests)
