add_subdirectory(upload)
