add_subdirectory(ingest)
