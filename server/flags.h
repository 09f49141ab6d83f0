// Command-line flags for semmapd and semmapctl, parsed by Boost.Program_options
// with the house's error messages: "--flag: unknown flag (did you mean
// --other? ...)", "--flag: missing value", "--flag: takes no value".
#pragma once

#include <cstddef>
#include <functional>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "semmap/core/status.h"

namespace semmap::flags {

// The flags a command knows, as written: "--save", "-k".
struct FlagSpec {
  std::vector<std::string> valued;    // take a value: --name VALUE or --name=VALUE
  std::vector<std::string> switches;  // take none: --name
};

struct ParsedFlag {
  std::string flag;   // as declared: "--save"
  std::string value;  // empty for a switch
};

struct ParsedArgs {
  std::vector<ParsedFlag> flags;        // in command-line order, repeats kept
  std::vector<std::string> positional;  // the other arguments, in order
};

// What to say about an unknown flag beyond "unknown flag": the whole message
// after "FLAG: " (e.g. a removed key's replacement), or nullopt for the
// default "unknown flag (did you mean ...)".
using UnknownFlagHint = std::function<std::optional<std::string>(const std::string& flag)>;

struct ParseOptions {
  std::string see_help;          // the end of every error: "see semmapd --help"
  UnknownFlagHint unknown_hint;  // optional; without one, "did you mean" picks from the spec's flags
};

// Parses argv[first..argc). A value may start with '-' ("--x -1.5"); long
// flags are never abbreviated (a script's flag must not change meaning when a
// new flag is added).
StatusOr<ParsedArgs> parseFlags(int argc, const char* const* argv, int first, const FlagSpec& spec,
                                const ParseOptions& options);

// The candidate `word` probably meant: one it is the last dotted part of
// (with '-' for '_': --queue-capacity for server.queue_capacity), else the
// closest within `max_distance` edits; nullopt if none is that close.
inline constexpr std::size_t kDefaultMaxSuggestionDistance = 3;  // a typo or two, not another word
std::optional<std::string> closestWord(std::string_view word, const std::vector<std::string>& candidates,
                                       std::size_t max_distance = kDefaultMaxSuggestionDistance);

}  // namespace semmap::flags
