// The flags parser semmapd and semmapctl share (Boost.Program_options with
// the house's messages): values, switches, order, and what a user who
// mistypes sees.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "flags.h"

namespace semmap::flags {
namespace {

using ::testing::ElementsAre;
using ::testing::HasSubstr;

const FlagSpec kSpec{{"--save", "--min-likelihood", "-k"}, {"--json", "--quiet"}};
const ParseOptions kOptions{"see tool --help", nullptr};

StatusOr<ParsedArgs> parse(std::vector<std::string> args) {
  args.insert(args.begin(), "tool");
  std::vector<const char*> argv;
  for (const std::string& a : args) argv.push_back(a.c_str());
  return parseFlags(static_cast<int>(argv.size()), argv.data(), 1, kSpec, kOptions);
}

std::string error(const std::vector<std::string>& args) {
  const auto parsed = parse(args);
  EXPECT_FALSE(parsed.ok()) << "parsed";
  return parsed.ok() ? "" : parsed.status().message();
}

std::vector<std::string> flagsOf(const ParsedArgs& p) {
  std::vector<std::string> out;
  for (const ParsedFlag& f : p.flags) out.push_back(f.flag + "=" + f.value);
  return out;
}

TEST(Flags, ValuesSwitchesAndPositionalsComeInCommandLineOrder) {
  const auto p = parse({"dir", "--save", "a.json", "--json", "-k", "3", "--save=b.json", "more"});
  ASSERT_TRUE(p.ok()) << p.status().message();
  EXPECT_THAT(flagsOf(*p), ElementsAre("--save=a.json", "--json=", "-k=3", "--save=b.json"));
  EXPECT_THAT(p->positional, ElementsAre("dir", "more"));
}

TEST(Flags, AValueMayBeNegativeOrEmpty) {
  const auto p = parse({"--min-likelihood", "-0.5", "--save=", "-k=3", "-k", "-4"});
  ASSERT_TRUE(p.ok()) << p.status().message();
  EXPECT_THAT(flagsOf(*p), ElementsAre("--min-likelihood=-0.5", "--save=", "-k=3", "-k=-4"));
  EXPECT_TRUE(p->positional.empty());
}

TEST(Flags, AMistypedFlagIsRefusedWithTheFlagItProbablyMeant) {
  EXPECT_EQ(error({"--min-likelyhood", "3"}),
            "--min-likelyhood: unknown flag (did you mean --min-likelihood? see tool --help)");
  EXPECT_EQ(error({"--frobnicate"}), "--frobnicate: unknown flag (see tool --help)");
  // Never an abbreviation: a flag added later must not change what a script's flag means.
  EXPECT_THAT(error({"--sav", "x"}), HasSubstr("--sav: unknown flag (did you mean --save?"));
}

TEST(Flags, AMissingValueOrAValueForASwitchIsRefused) {
  EXPECT_EQ(error({"--save"}), "--save: missing value (--save=VALUE or --save VALUE)");
  EXPECT_EQ(error({"--save", "--json"}), "--save: missing value (--save=VALUE or --save VALUE)");
  EXPECT_EQ(error({"--json=yes"}), "--json: takes no value");
  EXPECT_EQ(error({"--json="}), "--json: takes no value") << "not a switch and an empty argument";
}

TEST(Flags, AHintReplacesTheUnknownFlagMessage) {
  const ParseOptions hinted{"see tool --help", [](const std::string& flag) -> std::optional<std::string> {
                              if (flag == "--old") return "removed: use --save";
                              return std::nullopt;
                            }};
  std::vector<const char*> argv = {"tool", "--old", "--other"};
  auto p = parseFlags(2, argv.data(), 1, kSpec, hinted);
  ASSERT_FALSE(p.ok());
  EXPECT_EQ(p.status().message(), "--old: removed: use --save");
  p = parseFlags(3, argv.data(), 2, kSpec, hinted);
  ASSERT_FALSE(p.ok());
  EXPECT_THAT(p.status().message(), HasSubstr("--other: unknown flag"));
}

TEST(Flags, TheClosestWordIsTheOneANameEndsWithOrAFewEditsAway) {
  const std::vector<std::string> names = {"server.queue_capacity", "mapper.preprocess.voxel_leaf_m"};
  EXPECT_EQ(closestWord("queue-capacity", names), "server.queue_capacity");
  EXPECT_EQ(closestWord("mapper.preprocess.voxl_leaf_m", names), "mapper.preprocess.voxel_leaf_m");
  EXPECT_EQ(closestWord("frobnicate", names), std::nullopt);
}

}  // namespace
}  // namespace semmap::flags
