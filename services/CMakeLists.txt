add_subdirectory(ingest)
add_subdirectory(merge)
add_subdirectory(reconstruct)
add_subdirectory(tiles)
