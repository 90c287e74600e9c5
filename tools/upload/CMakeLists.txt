semedge_add_executable(NAME semedge-upload
  SRCS main.cc
  LINK
    semedge::uploader
    semedge::auth
    semedge::submap
    absl::flags
    absl::flags_parse
    absl::flags_usage
)
