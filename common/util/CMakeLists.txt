semedge_add_library(NAME util
  SRCS
    file.cc
    hex.cc
    logging.cc
    sha256.cc
  PUBLIC_LINK
    absl::status
    absl::statusor
    absl::strings
    spdlog::spdlog
  PRIVATE_LINK
    OpenSSL::Crypto
)
semedge_add_test(NAME util_test SRCS util_test.cc LINK semedge::util)
