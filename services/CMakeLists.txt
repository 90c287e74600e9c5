add_subdirectory(ingest)
add_subdirectory(merge)
