// Command-line parsing shared by semmapctl's subcommands.
#pragma once

#include <map>
#include <set>
#include <string>
#include <vector>

#include "semmap/core/status.h"

namespace semmap::tools {

struct Args {
  std::vector<std::string> positional;
  std::map<std::string, std::string> options;  // --name value (or -k value)
  std::set<std::string> flags;                 // --name

  bool has(const std::string& name) const { return options.count(name) > 0; }
  std::string get(const std::string& name, const std::string& fallback = "") const;
};

// `valued` lists the options that take a value (`--name value` or
// `--name=value`); anything else starting with "-" must be a known flag
// (Boost.Program_options, with semmapd's messages: server/flags.h).
StatusOr<Args> parseArgs(int argc, char** argv, int first, const std::set<std::string>& valued,
                         const std::set<std::string>& known_flags);

StatusOr<double> parseNumber(const std::string& text, const std::string& name);
StatusOr<std::uint64_t> parseCount(const std::string& text, const std::string& name);

// Prints "semmapctl: message" and returns the exit code (2 for usage errors).
int fail(const Status& s);

}  // namespace semmap::tools
