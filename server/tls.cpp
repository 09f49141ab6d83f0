#include "tls.h"

#include <openssl/err.h>
#include <openssl/ssl.h>
#include <openssl/x509.h>

#include <boost/asio/ssl/context.hpp>
#include <cerrno>
#include <cstring>
#include <fstream>
#include <sstream>

namespace semmap::server {
namespace {

namespace ssl = boost::asio::ssl;

StatusOr<std::string> readPem(const std::string& path, const char* key) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    return Status::InvalidArgument(std::string(key) + ": cannot read '" + path + "': " + std::strerror(errno));
  }
  std::ostringstream text;
  text << in.rdbuf();
  if (text.str().find("-----BEGIN ") == std::string::npos) {
    return Status::InvalidArgument(std::string(key) + ": '" + path + "' is not a PEM file (no -----BEGIN line)");
  }
  return text.str();
}

// OpenSSL's own words for what went wrong ("key values mismatch").
std::string opensslReason(const boost::system::error_code& ec) {
  if (ec.category() == boost::asio::error::get_ssl_category()) {
    if (const char* reason = ERR_reason_error_string(static_cast<unsigned long>(ec.value()))) return reason;
  }
  return ec.message();
}

// The HTTP API's server-side context (TlsMaterial::http_context).
StatusOr<std::shared_ptr<ssl::context>> makeServerSslContext(const TlsMaterial& tls) {
  auto context = std::make_shared<ssl::context>(ssl::context::tls_server);
  boost::system::error_code ec;
  context->set_options(ssl::context::default_workarounds | ssl::context::no_sslv2 | ssl::context::no_sslv3 |
                           ssl::context::no_tlsv1 | ssl::context::no_tlsv1_1 | ssl::context::single_dh_use,
                       ec);
  if (ec) return Status::Internal("TLS: cannot set protocol options: " + opensslReason(ec));
  context->use_certificate_chain(boost::asio::buffer(tls.cert_chain_pem), ec);
  if (ec) return Status::InvalidArgument("tls.cert_file: not a usable certificate chain: " + opensslReason(ec));
  context->use_private_key(boost::asio::buffer(tls.private_key_pem), ssl::context::pem, ec);
  const bool key_mismatch = ec && ec.category() == boost::asio::error::get_ssl_category() &&
                            ERR_GET_REASON(static_cast<unsigned long>(ec.value())) == X509_R_KEY_VALUES_MISMATCH;
  if (key_mismatch || (!ec && SSL_CTX_check_private_key(context->native_handle()) != 1)) {
    ERR_clear_error();
    return Status::InvalidArgument("tls.key_file: the key does not belong to the certificate in tls.cert_file");
  }
  if (ec) {
    return Status::InvalidArgument("tls.key_file: not a usable private key (encrypted keys are not supported): " +
                                   opensslReason(ec));
  }
  if (!tls.client_ca_pem.empty()) {
    context->add_certificate_authority(boost::asio::buffer(tls.client_ca_pem), ec);
    if (ec) return Status::InvalidArgument("tls.client_ca_file: not a usable CA certificate: " + opensslReason(ec));
    context->set_verify_mode(ssl::verify_peer | ssl::verify_fail_if_no_peer_cert);
  }
  return context;
}

}  // namespace

StatusOr<TlsMaterial> loadTls(const TlsConfig& config) {
  TlsMaterial tls;
  SEMMAP_ASSIGN_OR_RETURN(tls.cert_chain_pem, readPem(config.cert_file, "tls.cert_file"));
  SEMMAP_ASSIGN_OR_RETURN(tls.private_key_pem, readPem(config.key_file, "tls.key_file"));
  if (!config.client_ca_file.empty()) {
    SEMMAP_ASSIGN_OR_RETURN(tls.client_ca_pem, readPem(config.client_ca_file, "tls.client_ca_file"));
  }
  SEMMAP_ASSIGN_OR_RETURN(tls.http_context, makeServerSslContext(tls));
  return tls;
}

}  // namespace semmap::server
