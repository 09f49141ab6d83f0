#include "cli_args.h"

#include <cmath>
#include <iostream>

#include "flags.h"

namespace semmap::tools {

std::string Args::get(const std::string& name, const std::string& fallback) const {
  auto it = options.find(name);
  return it == options.end() ? fallback : it->second;
}

StatusOr<Args> parseArgs(int argc, char** argv, int first, const std::set<std::string>& valued,
                         const std::set<std::string>& known_flags) {
  const flags::FlagSpec spec{{valued.begin(), valued.end()}, {known_flags.begin(), known_flags.end()}};
  auto parsed = flags::parseFlags(argc, argv, first, spec, {"see semmapctl --help", nullptr});
  if (!parsed.ok()) return parsed.status();
  Args a;
  a.positional = std::move(parsed->positional);
  for (flags::ParsedFlag& f : parsed->flags) {
    if (valued.count(f.flag)) {
      a.options[f.flag] = std::move(f.value);
    } else {
      a.flags.insert(f.flag);
    }
  }
  return a;
}

StatusOr<double> parseNumber(const std::string& text, const std::string& name) {
  try {
    std::size_t used = 0;
    const double v = std::stod(text, &used);
    if (used == text.size() && std::isfinite(v)) return v;
  } catch (const std::exception&) {
  }
  return Status::InvalidArgument(name + " needs a number, got '" + text + "'");
}

StatusOr<std::uint64_t> parseCount(const std::string& text, const std::string& name) {
  if (!text.empty() && text.find_first_not_of("0123456789") == std::string::npos) {
    try {
      return static_cast<std::uint64_t>(std::stoull(text));
    } catch (const std::exception&) {
    }
  }
  return Status::InvalidArgument(name + " needs a non-negative integer, got '" + text + "'");
}

int fail(const Status& s) {
  std::cerr << "semmapctl: " << s.message() << "\n";
  return s.code() == StatusCode::kInvalidArgument ? 2 : 1;
}

}  // namespace semmap::tools
