# Migrations are compiled in, so that every program carries the schema it was built for.
file(GLOB SEMEDGE_MIGRATION_FILES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/deploy/migrations/*.sql)
list(SORT SEMEDGE_MIGRATION_FILES)
set(SEMEDGE_MIGRATIONS_INIT "")
foreach(path ${SEMEDGE_MIGRATION_FILES})
  get_filename_component(name ${path} NAME_WE)
  string(REGEX MATCH "^[0-9]+" version ${name})
  # "0008" would be an octal literal in C++: strip the leading zeros.
  math(EXPR version "${version}" OUTPUT_FORMAT DECIMAL)
  file(READ ${path} sql)
  string(APPEND SEMEDGE_MIGRATIONS_INIT
    "    {${version}, \"${name}\", R\"semedge_sql(${sql})semedge_sql\"},\n")
endforeach()
configure_file(migrations_data.cc.in ${CMAKE_CURRENT_BINARY_DIR}/migrations_data.cc @ONLY)

semedge_add_library(NAME db
  SRCS
    arrays.cc
    connection.cc
    embedded_postgis.cc
    migrations.cc
    ${CMAKE_CURRENT_BINARY_DIR}/migrations_data.cc
  PUBLIC_LINK
    absl::status
    absl::statusor
    absl::strings
    PostgreSQL::PostgreSQL
  PRIVATE_LINK
    spdlog::spdlog
)

semedge_add_library(NAME db_testing
  SRCS
    test_database.cc
  PUBLIC_LINK
    semedge::db
    GTest::gtest
)

semedge_add_test(NAME db_test
  SRCS
    arrays_test.cc
    connection_test.cc
    migrations_test.cc
  LINK
    semedge::db_testing
    Threads::Threads
)
