semedge_add_executable(NAME semedge-devdb
  SRCS main.cc
  LINK
    semedge::db
    absl::flags
    absl::flags_parse
    absl::flags_usage
)
