add_subdirectory(ingest)
add_subdirectory(merge)
add_subdirectory(tiles)
