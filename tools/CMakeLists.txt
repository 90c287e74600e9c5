add_subdirectory(bench)
add_subdirectory(devdb)
add_subdirectory(upload)
add_subdirectory(eval)
