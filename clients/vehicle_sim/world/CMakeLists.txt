find_package(Boost 1.71 REQUIRED)
find_package(ZLIB REQUIRED)
find_package(BZip2 REQUIRED)
find_package(EXPAT REQUIRED)
find_package(Threads REQUIRED)

semedge_add_library(
  NAME sim_world
  SRCS
    built_in_world.cc
    enu_frame.cc
    geojson.cc
    geometry.cc
    grid_index.cc
    ground_model.cc
    osm_world.cc
    road_network.cc
    terrain.cc
    world.cc
    world_builder.cc
  PUBLIC_LINK
    Eigen3::Eigen
    PkgConfig::GEOGRAPHICLIB
    absl::status
    absl::statusor
    absl::strings
  PRIVATE_LINK
    Boost::headers
    ZLIB::ZLIB
    BZip2::BZip2
    EXPAT::EXPAT
    Threads::Threads
)

# Boost 1.74 headers that Boost.Geometry includes announce their own deprecation.
target_compile_definitions(semedge_sim_world PRIVATE BOOST_ALLOW_DEPRECATED_HEADERS)

# The shared OSM extracts live beside the repository; tests also honour
# SEMEDGE_SHARED_DIR at run time.
set(SEMEDGE_SHARED_DIR "${PROJECT_SOURCE_DIR}/../shared" CACHE PATH "Shared data directory")

semedge_add_library(NAME sim_shared_extract
  SRCS shared_extract.cc
  PUBLIC_LINK semedge::sim_world
)
target_compile_definitions(semedge_sim_shared_extract PRIVATE
  SEMEDGE_SHARED_DIR_DEFAULT="${SEMEDGE_SHARED_DIR}")

semedge_add_test(NAME sim_world_test SRCS world_test.cc LINK semedge::sim_world TIMEOUT 120)
semedge_add_test(NAME sim_world_geometry_test SRCS geometry_test.cc LINK semedge::sim_world)
semedge_add_test(NAME sim_world_geojson_test SRCS geojson_test.cc LINK semedge::sim_world)
semedge_add_test(NAME sim_osm_world_test SRCS osm_world_test.cc LINK semedge::sim_shared_extract
  TIMEOUT 180)
