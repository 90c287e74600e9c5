add_subdirectory(devdb)
add_subdirectory(upload)
