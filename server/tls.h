// TLS for semmapd's two APIs. The files ServerConfig::tls names are read
// once at start and checked with OpenSSL (readable, PEM, the key belongs to
// the certificate), so that a wrong path or key stops semmapd with a message
// naming the setting instead of gRPC's generic "cannot listen".
// Pure functions; thread-safe.
#pragma once

#include <memory>
#include <string>

#include "config.h"
#include "semmap/core/status.h"

namespace boost::asio::ssl {
class context;
}  // namespace boost::asio::ssl

namespace semmap::server {

struct TlsMaterial {
  std::string cert_chain_pem;   // for gRPC's credentials
  std::string private_key_pem;
  std::string client_ca_pem;  // empty: clients are not asked for a certificate
  // The HTTP API's OpenSSL context, built from the same files (building it
  // is what checks them): TLS 1.2 or newer, and with a client CA, a client
  // certificate it signed is required.
  std::shared_ptr<boost::asio::ssl::context> http_context;
};

// Reads and checks the files of an enabled TlsConfig.
StatusOr<TlsMaterial> loadTls(const TlsConfig& config);

}  // namespace semmap::server
