#pragma once
// TLS contexts from files, with errors that name the file and what is wrong
// with it. TLS 1.2 or newer, OpenSSL's default ciphers.

#include <boost/asio/ssl/context.hpp>
#include <memory>
#include <string>

#include "common/status.h"

namespace sonomap::net {

// The server's: a PEM certificate chain (the leaf first) and its private key.
Result<std::unique_ptr<boost::asio::ssl::context>> ServerTlsContext(const std::string& cert_path,
                                                                     const std::string& key_path);

// A client's that verifies the server: against the PEM CA bundle `ca_path`,
// or the system's trust store when it is empty. The host name is checked per
// connection (VerifyHost).
Result<std::unique_ptr<boost::asio::ssl::context>> ClientTlsContext(const std::string& ca_path);

}  // namespace sonomap::net
