semedge_add_executable(NAME semedge-bench-ingest
  SRCS ingest_bench.cc
  LINK
    semedge::ingest_grpc
    semedge::uploader
    semedge::submap
    semedge::db
    semedge::util
    absl::flags
    absl::flags_parse
)

if(TARGET semedge_sim_app)
  semedge_add_executable(NAME semedge-bench-sim
    SRCS sim_bench.cc
    LINK
      semedge::sim_app
      semedge::sim_shared_extract
      absl::flags
      absl::flags_parse
  )

  semedge_add_executable(NAME semedge-bench-merge
    SRCS merge_bench.cc
    LINK
      semedge::merge_worker
      semedge::merge_testing
      absl::flags
      absl::flags_parse
  )
endif()

# Reconstruct core on drives recorded in the built-in town (true poses): accuracy against the
# world's ground truth, ms per keyframe, memory. Uses the merge tests' recording helper.
if(TARGET semedge_sim_app)
  semedge_add_executable(NAME semedge-bench-reconstruct
    SRCS
      reconstruct_bench.cc
    LINK
      semedge::reconstruct_testing
      absl::flags
      absl::flags_parse
  )
endif()

# --- semedge-bench-tiles: the tile server against the raw ST_AsMVT query (scripts/bench.sh tiles).
semedge_add_executable(NAME semedge-bench-tiles
  SRCS tiles_bench.cc
  LINK
    semedge::tiles_http
    semedge::tiles_testing
    semedge::service_process
    semedge::db
    semedge::util
    fmt::fmt
    nlohmann_json::nlohmann_json
    PkgConfig::CPP_HTTPLIB
    absl::flags
    absl::flags_parse
    Threads::Threads
)
# Its default map is made by semedge-eval (--map reconstructed).
if(TARGET semedge_sim_app)
  add_dependencies(semedge-bench-tiles semedge-eval)
endif()

# --- semedge-bench-load: semedge-ingest under a fleet of vehicles (scripts/bench.sh load).
if(TARGET semedge_sim_app)
  semedge_add_executable(NAME semedge-bench-load
    SRCS load_bench.cc
    LINK
      semedge::eval_scenario
      semedge::uploader
      semedge::auth
      semedge::db
      semedge::submap
      absl::flags
      absl::flags_parse
      Threads::Threads
  )
endif()
