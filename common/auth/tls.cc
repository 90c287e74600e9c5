#include "common/auth/tls.h"

#include <grpcpp/security/server_credentials.h>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "common/util/file.h"

namespace semedge::auth {
namespace {

// A PEM file's content, checked for the block it must hold (gRPC's own error for a wrong
// file comes later and names no file).
absl::StatusOr<std::string> ReadPem(const std::string& path, const char* what) {
  absl::StatusOr<std::string> pem = util::ReadFileToString(path);
  if (!pem.ok()) return pem.status();
  if (!absl::StrContains(*pem, "-----BEGIN ")) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": not a PEM file (need ", what, ")"));
  }
  return pem;
}

}  // namespace

absl::StatusOr<std::shared_ptr<grpc::ServerCredentials>> TlsServerCredentials(const std::string& cert_chain_file,
                                                                              const std::string& private_key_file) {
  absl::StatusOr<std::string> chain = ReadPem(cert_chain_file, "a certificate chain");
  if (!chain.ok()) return chain.status();
  absl::StatusOr<std::string> key = ReadPem(private_key_file, "a private key");
  if (!key.ok()) return key.status();
  grpc::SslServerCredentialsOptions options;
  options.pem_key_cert_pairs.push_back({*key, *chain});
  return grpc::SslServerCredentials(options);
}

absl::StatusOr<std::shared_ptr<grpc::ChannelCredentials>> TlsChannelCredentials(const std::string& root_ca_file) {
  absl::StatusOr<std::string> roots = ReadPem(root_ca_file, "a CA certificate");
  if (!roots.ok()) return roots.status();
  grpc::SslCredentialsOptions options;
  options.pem_root_certs = *roots;
  return grpc::SslCredentials(options);
}

}  // namespace semedge::auth
