#pragma once

#include <memory>
#include <string>

#include <grpcpp/security/credentials.h>
#include <grpcpp/security/server_credentials.h>

#include "absl/status/statusor.h"

namespace semedge::auth {

// TLS for the gRPC services, from PEM files (a certificate chain and its private key on the
// server, the certificate authority that signed it on the client). Errors name the file.
//
//   auto server_creds = TlsServerCredentials("/etc/semedge/ingest.crt", "/etc/semedge/ingest.key");
//   auto channel_creds = TlsChannelCredentials("/etc/semedge/ca.crt");
absl::StatusOr<std::shared_ptr<grpc::ServerCredentials>> TlsServerCredentials(const std::string& cert_chain_file,
                                                                              const std::string& private_key_file);
absl::StatusOr<std::shared_ptr<grpc::ChannelCredentials>> TlsChannelCredentials(const std::string& root_ca_file);

}  // namespace semedge::auth
