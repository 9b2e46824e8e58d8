#include "common/beast/tls_context.h"

#include <openssl/bio.h>
#include <openssl/err.h>
#include <openssl/x509.h>

#include <filesystem>

namespace sonomap::net {

namespace ssl = boost::asio::ssl;

namespace {

// OpenSSL's own reason ("key values mismatch") says more than asio's category.
std::string Reason(const std::string& otherwise) {
  const unsigned long e = ERR_get_error();
  ERR_clear_error();
  if (e != 0) {
    const char* reason = ERR_reason_error_string(e);
    if (reason) return reason;
  }
  return otherwise;
}
std::string Reason(const boost::system::error_code& ec) { return Reason(ec.message()); }

Status Readable(const std::string& flag, const std::string& path) {
  std::error_code fs_ec;
  if (path.empty()) return Status::Error(flag + ": a file is required");
  if (!std::filesystem::is_regular_file(path, fs_ec)) return Status::Error(flag + " " + path + ": not a file");
  return OkStatus();
}

std::unique_ptr<ssl::context> Base(ssl::context::method method) {
  auto context = std::make_unique<ssl::context>(method);
  context->set_options(ssl::context::default_workarounds | ssl::context::no_sslv2 | ssl::context::no_sslv3 |
                       ssl::context::no_tlsv1 | ssl::context::no_tlsv1_1 | ssl::context::single_dh_use);
  // TLS 1.2 with forward secrecy and AEAD only (no static RSA, no CBC such
  // as AES128-SHA); TLS 1.3's suites are all of that kind already.
  SSL_CTX_set_cipher_list(context->native_handle(), "ECDHE+AESGCM:ECDHE+CHACHA20");
  return context;
}

}  // namespace

Result<std::unique_ptr<ssl::context>> ServerTlsContext(const std::string& cert_path, const std::string& key_path) {
  if (auto s = Readable("--tls-cert", cert_path); !s.ok()) return s;
  if (auto s = Readable("--tls-key", key_path); !s.ok()) return s;
  auto context = Base(ssl::context::tls_server);
  boost::system::error_code ec;
  context->use_certificate_chain_file(cert_path, ec);
  if (ec) return Status::Error("--tls-cert " + cert_path + ": not a PEM certificate chain (" + Reason(ec) + ")");
  context->use_private_key_file(key_path, ssl::context::pem, ec);
  // OpenSSL checks the key against the certificate as it loads it.
  const std::string mismatch = ": not the private key of the certificate in " + cert_path;
  if (ec) {
    const std::string reason = Reason(ec);
    if (reason.find("mismatch") != std::string::npos) return Status::Error("--tls-key " + key_path + mismatch);
    return Status::Error("--tls-key " + key_path + ": not a PEM private key (" + reason + ")");
  }
  if (SSL_CTX_check_private_key(context->native_handle()) != 1) {
    ERR_clear_error();
    return Status::Error("--tls-key " + key_path + mismatch);
  }
  // An expired certificate (or one not valid yet) fails every client's
  // handshake: better one line at start than a server nobody can reach.
  if (const X509* leaf = SSL_CTX_get0_certificate(context->native_handle())) {
    const auto when = [](const ASN1_TIME* t) {
      std::string text = "?";
      if (BIO* bio = BIO_new(BIO_s_mem())) {
        if (ASN1_TIME_print(bio, t) == 1) {
          char buffer[64] = {};
          const int n = BIO_read(bio, buffer, sizeof buffer - 1);
          if (n > 0) text.assign(buffer, static_cast<size_t>(n));
        }
        BIO_free(bio);
      }
      return text;
    };
    if (X509_cmp_current_time(X509_get0_notAfter(leaf)) < 0)
      return Status::Error("--tls-cert " + cert_path + ": the certificate expired on " + when(X509_get0_notAfter(leaf)));
    if (X509_cmp_current_time(X509_get0_notBefore(leaf)) > 0)
      return Status::Error("--tls-cert " + cert_path + ": the certificate is not valid before " + when(X509_get0_notBefore(leaf)));
  }
  return context;
}

Result<std::unique_ptr<ssl::context>> ClientTlsContext(const std::string& ca_path) {
  auto context = Base(ssl::context::tls_client);
  boost::system::error_code ec;
  if (ca_path.empty()) {
    context->set_default_verify_paths(ec);
    if (ec) return Status::Error("the system's CA certificates: " + Reason(ec));
  } else {
    if (auto s = Readable("--ca", ca_path); !s.ok()) return s;
    context->load_verify_file(ca_path, ec);
    if (ec) return Status::Error("--ca " + ca_path + ": not a PEM CA certificate (" + Reason(ec) + ")");
  }
  context->set_verify_mode(ssl::verify_peer);
  return context;
}

}  // namespace sonomap::net
