// semmapd over TLS: the real server process with certificates made for the
// run (tests/support/make_test_certs.sh), and the C++ client (what semmapctl
// uses). The HTTP side over TLS is tests/http/test_tls.py.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>

#include "semmap/client/client.h"
#include "server_process.h"

namespace semmap {
namespace {

namespace ts = test_support;
using ::testing::HasSubstr;

const std::filesystem::path kOut = SEMMAP_TEST_OUTPUT_DIR;

std::string logPath(const std::string& name) {
  const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
  const std::filesystem::path dir = kOut / info->name();
  std::filesystem::create_directories(dir);
  return (dir / name).string();
}

// One set of certificates per process, in the first test's folder (CTest
// runs each test in a process of its own, in parallel).
const std::filesystem::path& certs() {
  static const std::filesystem::path dir = [] {
    const std::filesystem::path d = std::filesystem::path(logPath("certs"));
    std::filesystem::remove_all(d);
    const std::string command = std::string(SEMMAP_MAKE_TEST_CERTS) + " " + d.string();
    EXPECT_EQ(std::system(command.c_str()), 0) << command;
    return d;
  }();
  return dir;
}

std::string cert(const char* name) { return (certs() / name).string(); }

std::vector<std::string> tlsArgs(bool mutual) {
  std::vector<std::string> args = {"--tls.cert_file=" + cert("server.pem"), "--tls.key_file=" + cert("server.key")};
  if (mutual) args.push_back("--tls.client_ca_file=" + cert("ca.pem"));
  return args;
}

// A client of `server` that trusts `ca` (empty: plaintext) and, with
// `client_cert`, presents that certificate ("client" or "other-client").
client::Client clientOf(const ts::ServerProcess& server, const char* ca, const char* client_cert = nullptr) {
  client::ClientOptions options;
  options.server = server.address();
  options.timeout_s = 5.0;
  if (ca) {
    const std::string name = client_cert ? client_cert : "";
    const Status s = client::useTlsFiles(options, cert(ca), client_cert ? cert((name + ".pem").c_str()) : "",
                                         client_cert ? cert((name + ".key").c_str()) : "");
    EXPECT_TRUE(s.ok()) << s;
  }
  return client::Client(options);
}

TEST(Tls, GrpcServesOverTlsAndRefusesPlaintextAndUntrustingClients) {
  auto server = ts::ServerProcess::start(SEMMAP_SEMMAPD, tlsArgs(false), logPath("semmapd.log"));
  ASSERT_TRUE(server.ok()) << server.status();
  EXPECT_THAT((*server)->log(), HasSubstr("tls=on"));

  auto maps = clientOf(**server, "ca.pem").listMaps();
  ASSERT_TRUE(maps.ok()) << maps.status();
  ASSERT_EQ(maps->maps_size(), 1);
  EXPECT_EQ(maps->maps(0).name(), "default");

  const auto plaintext = clientOf(**server, nullptr).listMaps();
  EXPECT_EQ(plaintext.status().code(), StatusCode::kUnavailable) << plaintext.status();
  // A client that does not trust the server's CA refuses the connection.
  const auto untrusting = clientOf(**server, "other-ca.pem").listMaps();
  EXPECT_EQ(untrusting.status().code(), StatusCode::kUnavailable) << untrusting.status();
  // Without tls.client_ca_file a client certificate is not needed, nor checked.
  EXPECT_TRUE(clientOf(**server, "ca.pem", "other-client").listMaps().ok());
}

TEST(Tls, MutualTlsAdmitsOnlyClientsWithACertificateFromTheClientCa) {
  auto server = ts::ServerProcess::start(SEMMAP_SEMMAPD, tlsArgs(true), logPath("semmapd.log"));
  ASSERT_TRUE(server.ok()) << server.status();
  EXPECT_THAT((*server)->log(), HasSubstr("tls=mutual"));

  auto admitted = clientOf(**server, "ca.pem", "client").listMaps();
  EXPECT_TRUE(admitted.ok()) << admitted.status();
  EXPECT_EQ(clientOf(**server, "ca.pem").listMaps().status().code(), StatusCode::kUnavailable);
  EXPECT_EQ(clientOf(**server, "ca.pem", "other-client").listMaps().status().code(), StatusCode::kUnavailable);
  // The map was not touched by the refused clients.
  auto info = clientOf(**server, "ca.pem", "client").getMap("default");
  ASSERT_TRUE(info.ok()) << info.status();
  EXPECT_EQ(info->map_version(), 0u);
}

// Client certificates identify clients, so no tokens are needed to listen
// on every address.
TEST(Tls, MutualTlsMayListenOnEveryAddressWithoutTokens) {
  std::vector<std::string> args = tlsArgs(true);
  args.insert(args.end(), {"--grpc", "0.0.0.0:0", "--http", "0.0.0.0:0"});
  auto server = ts::ServerProcess::start(SEMMAP_SEMMAPD, args, logPath("semmapd.log"));
  ASSERT_TRUE(server.ok()) << server.status();
  client::ClientOptions options;
  options.server = "127.0.0.1:" + (*server)->address().substr((*server)->address().rfind(':') + 1);
  options.timeout_s = 5.0;
  ASSERT_TRUE(client::useTlsFiles(options, cert("ca.pem"), cert("client.pem"), cert("client.key")).ok());
  EXPECT_TRUE(client::Client(options).listMaps().ok());
}

TEST(Tls, BadCertificateFilesStopTheStartWithAMessageNamingTheSetting) {
  const std::filesystem::path dir = std::filesystem::path(logPath("semmapd.log")).parent_path();
  struct Case {
    std::vector<std::string> args;
    std::string message;
  };
  const std::string not_pem = (dir / "not.pem").string();
  { std::ofstream(not_pem) << "hello\n"; }
  const std::vector<Case> cases = {
      {{"--tls.cert_file=" + (dir / "missing.pem").string(), "--tls.key_file=" + cert("server.key")},
       "tls.cert_file: cannot read '" + (dir / "missing.pem").string() + "': No such file or directory"},
      {{"--tls.cert_file=" + cert("server.pem"), "--tls.key_file=" + not_pem},
       "tls.key_file: '" + not_pem + "' is not a PEM file"},
      {{"--tls.cert_file=" + cert("server.pem"), "--tls.key_file=" + cert("other.key")},
       "tls.key_file: the key does not belong to the certificate in tls.cert_file"},
      {{"--tls.cert_file=" + cert("server.key"), "--tls.key_file=" + cert("server.key")},
       "tls.cert_file: not a usable certificate chain"},
      {{"--tls.cert_file=" + cert("server.pem"), "--tls.key_file=" + cert("server.key"),
        "--tls.client_ca_file=" + (dir / "nope.pem").string()},
       "tls.client_ca_file: cannot read"},
      {{"--tls.cert_file=" + cert("server.pem")}, "give both tls.cert_file and tls.key_file"},
  };
  int i = 0;
  for (const Case& c : cases) {
    std::vector<std::string> args = c.args;
    args.insert(args.end(), {"--db", (dir / ("db" + std::to_string(i) + ".db")).string()});
    const auto [code, log] =
        ts::ServerProcess::run(SEMMAP_SEMMAPD, args, (dir / ("start" + std::to_string(i++) + ".log")).string());
    EXPECT_NE(code, 0) << c.message;
    EXPECT_THAT(log, HasSubstr(c.message));
  }
}

TEST(Tls, TheClientNamesATlsFileItCannotRead) {
  client::ClientOptions options;
  const Status s = client::useTlsFiles(options, "/nonexistent/ca.pem", "", "");
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(), HasSubstr("/nonexistent/ca.pem"));
  EXPECT_FALSE(options.tls);
  EXPECT_THAT(client::useTlsFiles(options, "", cert("client.pem"), "").message(), HasSubstr("give both or neither"));
}

}  // namespace
}  // namespace semmap
