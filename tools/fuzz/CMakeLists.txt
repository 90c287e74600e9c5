# libFuzzer targets, only in the sanitized clang configuration (-DSEMEDGE_FUZZ=ON, set up by
# cmake/SemedgeFuzz.cmake; scripts/fuzz.sh configures, builds and runs them).
if(NOT SEMEDGE_FUZZ)
  return()
endif()

# The ingest's decode and validate path on arbitrary bytes (submap_fuzzer.cc).
semedge_add_executable(NAME semedge-fuzz-submap
  SRCS submap_fuzzer.cc
  LINK
    semedge::submap
)
target_link_options(semedge-fuzz-submap PRIVATE -fsanitize=fuzzer)

# Its seed corpus: random valid submaps and truncations (seeds_main.cc).
semedge_add_executable(NAME semedge-fuzz-seeds
  SRCS seeds_main.cc
  LINK
    semedge::submap
    absl::flags
    absl::flags_parse
    absl::flags_usage
)
