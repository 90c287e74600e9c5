# semedge-tiles: the read path (see tiles_core.h for the publication contract).
find_package(ZLIB REQUIRED)
# GLOBAL: the benchmark in tools/bench links it too.
pkg_check_modules(CPP_HTTPLIB REQUIRED IMPORTED_TARGET GLOBAL cpp-httplib)

semedge_add_library(NAME tiles_core
  SRCS
    gzip.cc
    metrics.cc
    tile_cache.cc
    tiles_core.cc
  PUBLIC_LINK
    semedge::db
    semedge::geo
    spdlog::spdlog
  PRIVATE_LINK
    semedge::submap
    semedge::util
    fmt::fmt
    nlohmann_json::nlohmann_json
    ZLIB::ZLIB
)

semedge_add_library(NAME tiles_testing
  SRCS
    tiles_test_util.cc
  PUBLIC_LINK
    semedge::tiles_core
  PRIVATE_LINK
    fmt::fmt
)

semedge_add_library(NAME tiles_grpc
  SRCS
    tiles_grpc.cc
  PUBLIC_LINK
    semedge::tiles_core
    semedge::proto
    gRPC::grpc++
  PRIVATE_LINK
    semedge::util
    gRPC::grpc++_reflection
)

semedge_add_library(NAME tiles_http
  SRCS
    tiles_http.cc
    viewer_page.cc
  PUBLIC_LINK
    semedge::tiles_core
  PRIVATE_LINK
    semedge::util
    nlohmann_json::nlohmann_json
    PkgConfig::CPP_HTTPLIB
    Threads::Threads
)

semedge_add_executable(NAME semedge-tiles
  SRCS main.cc
  LINK
    semedge::tiles_grpc
    semedge::tiles_http
    semedge::db
    semedge::util
    absl::flags
    absl::flags_parse
    absl::flags_usage
)

semedge_add_test(NAME tile_cache_test
  SRCS tile_cache_test.cc
  LINK semedge::tiles_core
  TIMEOUT 60
)

semedge_add_test(NAME tiles_core_test
  SRCS tiles_core_test.cc
  LINK
    semedge::tiles_core
    semedge::tiles_testing
    semedge::db_testing
    semedge::util
    fmt::fmt
    nlohmann_json::nlohmann_json
    Threads::Threads
  TIMEOUT 120
)

# A throwaway PostGIS with a small published map, for the client tests below.
semedge_add_executable(NAME semedge-tiles-fixture
  SRCS tiles_fixture.cc
  LINK
    semedge::tiles_testing
    semedge::db
    absl::flags
    absl::flags_parse
    Threads::Threads
)

semedge_add_test(NAME tiles_server_test
  SRCS tiles_server_test.cc
  LINK
    semedge::tiles_grpc
    semedge::tiles_http
    semedge::tiles_testing
    semedge::db_testing
    semedge::util
    fmt::fmt
    nlohmann_json::nlohmann_json
    PkgConfig::CPP_HTTPLIB
    Threads::Threads
  TIMEOUT 120
)

# Real clients against semedge-tiles on loopback; each skips (77) where its tool is absent
# (scripts/setup.sh installs them).
foreach(client ogr_client python_client viewer)
  add_test(NAME services/tiles/${client}_test
    COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/${client}_test.sh ${CMAKE_BINARY_DIR}/bin ${PROJECT_SOURCE_DIR}/proto)
  set_tests_properties(services/tiles/${client}_test PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 120)
endforeach()
