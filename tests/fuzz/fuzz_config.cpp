// Fuzzes semmapd's configuration: a TOML file (applyToml) and command-line
// flags (parseCommandLine). The input is the file's text, optionally
// followed by a NUL byte and NUL-separated flags ("--grpc\0127.0.0.1:0").
// Properties: errors carry a message; and a configuration that parses and
// validates prints (--print-config, toToml) as a file that reads back to
// the same configuration, which is how deploy/semmapd.toml is made.
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "config.h"
#include "fuzz_check.h"

using namespace semmap;
using namespace semmap::server;

namespace {

// toToml() leaves the secrets out, so a config with tokens cannot come back
// whole: compare what is printed.
void checkRoundTrip(ServerConfig config, const char* origin) {
  config.auth.tokens.clear();
  const std::string printed = toToml(config);
  ServerConfig reread;
  const Status status = applyToml(printed, "printed.toml", reread);
  SEMMAP_FUZZ_CHECK(status.ok(), "toToml() of a config from %s does not read back: %s\n%s", origin,
                    status.message().c_str(), printed.c_str());
  const std::string again = toToml(reread);
  SEMMAP_FUZZ_CHECK(again == printed, "toToml() of a config from %s reads back different:\n%s\n---\n%s", origin,
                    printed.c_str(), again.c_str());
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view input(reinterpret_cast<const char*>(data), size);
  const std::size_t nul = input.find('\0');
  const std::string toml(input.substr(0, nul));

  ServerConfig from_file;
  const Status applied = applyToml(toml, "fuzz.toml", from_file);
  SEMMAP_FUZZ_CHECK(applied.ok() || !applied.message().empty(), "a TOML error without a message");
  if (applied.ok()) {
    const Status valid = from_file.validate();
    SEMMAP_FUZZ_CHECK(valid.ok() || !valid.message().empty(), "a validation error without a message");
    if (valid.ok()) checkRoundTrip(from_file, "a file");
  }
  if (nul == std::string_view::npos) return 0;

  // Flags. --config would read a file the input names: left out.
  std::vector<std::string> args = {"semmapd"};
  std::string_view rest = input.substr(nul + 1);
  while (!rest.empty()) {
    const std::size_t end = rest.find('\0');
    const std::string_view arg = rest.substr(0, end);
    if (arg != "--config" && !arg.starts_with("--config=")) args.emplace_back(arg);
    if (end == std::string_view::npos) break;
    rest.remove_prefix(end + 1);
  }
  std::vector<const char*> argv;
  for (const std::string& a : args) argv.push_back(a.c_str());
  const StatusOr<CommandLine> line = parseCommandLine(static_cast<int>(argv.size()), argv.data());
  if (!line.ok()) {
    SEMMAP_FUZZ_CHECK(!line.status().message().empty(), "a flag error without a message");
    return 0;
  }
  if (!line->show_help && !line->show_version) checkRoundTrip(line->config, "flags");
  return 0;
}
