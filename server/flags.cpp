#include "flags.h"

#include <algorithm>
#include <boost/program_options.hpp>

namespace semmap::flags {

namespace po = boost::program_options;

namespace {

// Unix style without abbreviations (allow_guessing) and without -abc for -a -b -c.
constexpr int kStyle = po::command_line_style::unix_style & ~po::command_line_style::allow_guessing &
                       ~po::command_line_style::allow_sticky;

// Boost's name for a declared flag: "save" for --save, ",k" for -k.
std::string boostName(const std::string& flag) {
  if (flag.starts_with("--")) return flag.substr(2);
  return "," + flag.substr(1);
}

po::options_description describe(const FlagSpec& spec) {
  po::options_description d;
  for (const std::string& f : spec.valued) d.add_options()(boostName(f).c_str(), po::value<std::string>());
  for (const std::string& f : spec.switches) d.add_options()(boostName(f).c_str(), po::bool_switch());
  return d;
}

// The flag as declared for Boost's key of a parsed option ("save", "-k").
std::string declaredFlag(const std::string& key) { return key.starts_with("-") ? key : "--" + key; }

// The flag a Boost error names, without a value glued on by '='.
std::string flagOf(const po::error_with_option_name& e) {
  std::string name = e.get_option_name();
  if (const std::size_t eq = name.find('='); eq != std::string::npos) name.resize(eq);
  return name;
}

Status unknownFlag(const std::string& flag, const FlagSpec& spec, const ParseOptions& options) {
  if (options.unknown_hint) {
    if (std::optional<std::string> hint = options.unknown_hint(flag))
      return Status::InvalidArgument(flag + ": " + *hint);
  }
  std::vector<std::string> candidates = spec.valued;
  candidates.insert(candidates.end(), spec.switches.begin(), spec.switches.end());
  const std::optional<std::string> meant = closestWord(flag, candidates);
  const std::string suggestion = meant ? "did you mean " + *meant + "? " : "";
  return Status::InvalidArgument(flag + ": unknown flag (" + suggestion + options.see_help + ")");
}

bool contains(const std::vector<std::string>& flags, const std::string& flag) {
  return std::find(flags.begin(), flags.end(), flag) != flags.end();
}

bool isDeclared(const std::string& flag, const FlagSpec& spec) {
  return contains(spec.valued, flag) || contains(spec.switches, flag);
}

Status missingValue(const std::string& flag) {
  return Status::InvalidArgument(flag + ": missing value (" + flag + "=VALUE or " + flag + " VALUE)");
}

Status takesNoValue(const std::string& flag) { return Status::InvalidArgument(flag + ": takes no value"); }

// The arguments as Boost reads them. Boost refuses "--name=" (an empty
// value: "--name" "" means the same) and takes "-k=3" for the value "=3"
// ("-k" "3"); a switch given "=" takes no value.
StatusOr<std::vector<std::string>> boostTokens(int argc, const char* const* argv, int first, const FlagSpec& spec) {
  std::vector<std::string> tokens;
  for (int i = first; i < argc; ++i) {
    const std::string arg = argv[i];
    const std::size_t eq = arg.find('=');
    const std::string flag = arg.substr(0, eq);
    const bool long_empty = arg.starts_with("--") && eq == arg.size() - 1;
    const bool short_with_value = !arg.starts_with("--") && arg.size() >= 3 && eq == 2;
    if (eq != std::string::npos && contains(spec.switches, flag)) return takesNoValue(flag);
    if ((long_empty || short_with_value) && contains(spec.valued, flag)) {
      tokens.push_back(flag);
      tokens.push_back(arg.substr(eq + 1));
    } else {
      tokens.push_back(arg);
    }
  }
  return tokens;
}

Status syntaxError(const po::invalid_command_line_syntax& e, const ParseOptions& options) {
  const std::string flag = flagOf(e);
  if (e.kind() == po::invalid_syntax::missing_parameter) return missingValue(flag);
  if (e.kind() == po::invalid_syntax::extra_parameter) return takesNoValue(flag);
  return Status::InvalidArgument(std::string(e.what()) + " (" + options.see_help + ")");
}

std::size_t editDistance(std::string_view a, std::string_view b) {
  std::vector<std::size_t> row(b.size() + 1);
  for (std::size_t j = 0; j <= b.size(); ++j) row[j] = j;
  for (std::size_t i = 1; i <= a.size(); ++i) {
    std::size_t diagonal = row[0];
    row[0] = i;
    for (std::size_t j = 1; j <= b.size(); ++j) {
      const std::size_t above = row[j];
      row[j] = std::min({row[j] + 1, row[j - 1] + 1, diagonal + (a[i - 1] == b[j - 1] ? 0 : 1)});
      diagonal = above;
    }
  }
  return row[b.size()];
}

std::string underscored(std::string_view s) {
  std::string out(s);
  std::replace(out.begin(), out.end(), '-', '_');
  return out;
}

}  // namespace

StatusOr<ParsedArgs> parseFlags(int argc, const char* const* argv, int first, const FlagSpec& spec,
                                const ParseOptions& options) {
  const po::options_description description = describe(spec);
  SEMMAP_ASSIGN_OR_RETURN(const std::vector<std::string> tokens, boostTokens(argc, argv, first, spec));
  po::parsed_options parsed(&description);
  try {
    parsed = po::command_line_parser(tokens).options(description).style(kStyle).run();
  } catch (const po::unknown_option& e) {
    return unknownFlag(flagOf(e), spec, options);
  } catch (const po::invalid_command_line_syntax& e) {
    return syntaxError(e, options);
  } catch (const po::error& e) {
    return Status::InvalidArgument(std::string(e.what()) + " (" + options.see_help + ")");
  }
  ParsedArgs out;
  for (const po::option& o : parsed.options) {
    if (o.position_key >= 0) {
      out.positional.push_back(o.value.at(0));
      continue;
    }
    const std::string flag = declaredFlag(o.string_key);
    const std::string value = o.value.empty() ? std::string() : o.value.front();
    // "--db --grpc X": Boost takes the next flag for --db's value.
    if (o.original_tokens.size() == 2 && isDeclared(value.substr(0, value.find('=')), spec)) {
      return missingValue(flag);
    }
    out.flags.push_back({flag, value});
  }
  return out;
}

std::optional<std::string> closestWord(std::string_view word, const std::vector<std::string>& candidates,
                                       std::size_t max_distance) {
  const std::string w = underscored(word);
  for (const std::string& c : candidates) {
    if (underscored(c).ends_with("." + w)) return c;
  }
  std::optional<std::string> best;
  std::size_t best_distance = max_distance + 1;
  for (const std::string& c : candidates) {
    const std::size_t d = editDistance(w, underscored(c));
    if (d < best_distance) {
      best_distance = d;
      best = c;
    }
  }
  return best;
}

}  // namespace semmap::flags
