// semmapd's configuration: defaults, TOML file, flags, their precedence, the
// error messages a user sees, --help and --print-config.
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "config.h"

namespace semmap::server {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;

// A TOML file in a fresh temporary directory, removed with it.
class TempFile {
 public:
  explicit TempFile(const std::string& text, const std::string& name = "semmapd.toml") {
    static int count = 0;
    dir_ = std::filesystem::temp_directory_path() /
           ("semmap_test_config_" + std::to_string(::getpid()) + "_" + std::to_string(++count));
    std::filesystem::create_directories(dir_);
    path_ = (dir_ / name).string();
    std::ofstream(path_) << text;
  }
  ~TempFile() {
    std::error_code ec;
    std::filesystem::remove_all(dir_, ec);
  }
  const std::string& path() const { return path_; }

 private:
  std::filesystem::path dir_;
  std::string path_;
};

StatusOr<CommandLine> parse(std::vector<std::string> args) {
  args.insert(args.begin(), "semmapd");
  std::vector<const char*> argv;
  for (const std::string& a : args) argv.push_back(a.c_str());
  return parseCommandLine(static_cast<int>(argv.size()), argv.data());
}

std::map<std::string, std::string> valuesOf(const ServerConfig& config) {
  std::map<std::string, std::string> values;
  for (const ParamInfo& p : listParameters(config)) values[p.name] = p.value;
  return values;
}

std::string valueOf(const ServerConfig& config, const std::string& name) {
  const auto values = valuesOf(config);
  const auto it = values.find(name);
  return it == values.end() ? "<no parameter " + name + ">" : it->second;
}

// A value of the parameter's type that differs from every default.
std::string otherValue(const ParamInfo& p) {
  if (p.type == "NUM") return "123.5";
  if (p.type == "INT") return "12345";
  if (p.type == "UINT") return "54321";
  if (p.type == "BOOL") return p.value == "true" ? "false" : "true";
  return "\"changed\"";
}

std::string applyError(const std::string& toml) {
  ServerConfig config;
  const Status s = applyToml(toml, "semmapd.toml", config);
  EXPECT_FALSE(s.ok()) << "accepted:\n" << toml;
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  return s.message();
}

std::string parseError(const std::vector<std::string>& args) {
  const auto r = parse(args);
  EXPECT_FALSE(r.ok()) << "accepted the command line";
  if (r.ok()) return {};
  EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument);
  return r.status().message();
}

// ---------------------------------------------------------------------------
// Defaults and the table

TEST(ConfigDefaults, EqualTheNamedConstants) {
  const auto parsed = parse({});
  ASSERT_TRUE(parsed.ok()) << parsed.status();
  const ServerConfig& c = parsed->config;
  EXPECT_EQ(c.grpc_address, ServerConfig::kDefaultGrpcAddress);
  EXPECT_EQ(c.log_level, ServerConfig::kDefaultLogLevel);
  EXPECT_EQ(c.max_message_bytes, ServerConfig::kDefaultMaxMessageBytes);
  EXPECT_EQ(c.keepalive_time_s, ServerConfig::kDefaultKeepaliveTimeS);
  EXPECT_EQ(c.keepalive_timeout_s, ServerConfig::kDefaultKeepaliveTimeoutS);
  EXPECT_EQ(c.queue_capacity, ServerConfig::kDefaultQueueCapacity);
  EXPECT_EQ(c.watch_history_events, ServerConfig::kDefaultWatchHistoryEvents);
  EXPECT_EQ(c.shutdown_grace_s, ServerConfig::kDefaultShutdownGraceS);
  EXPECT_EQ(c.default_map, ServerConfig::kDefaultMapName);
  EXPECT_EQ(c.db_path, ServerConfig::kDefaultDbPath);
  EXPECT_EQ(c.commit_batch_frames, ServerConfig::kDefaultCommitBatchFrames);
  EXPECT_EQ(c.change_log_retention, ServerConfig::kDefaultChangeLogRetention);

  const MapperConfig& m = c.mapper;
  EXPECT_EQ(m.limits.max_image_side, FrameLimits::kDefaultMaxImageSide);
  EXPECT_EQ(m.limits.rigid_tolerance, FrameLimits::kDefaultRigidTolerance);
  EXPECT_EQ(m.limits.max_detections, FrameLimits::kDefaultMaxDetections);
  EXPECT_EQ(m.limits.max_label_length, FrameLimits::kDefaultMaxLabelLength);
  EXPECT_EQ(m.preprocess.min_range_m, PreprocessConfig::kDefaultMinRangeM);
  EXPECT_EQ(m.preprocess.max_range_m, PreprocessConfig::kDefaultMaxRangeM);
  EXPECT_EQ(m.preprocess.voxel_leaf_m, PreprocessConfig::kDefaultVoxelLeafM);
  const PlaneRemovalConfig& planes = m.preprocess.planes;
  EXPECT_EQ(planes.distance_threshold_m, PlaneRemovalConfig::kDefaultDistanceThresholdM);
  EXPECT_EQ(planes.max_iterations, PlaneRemovalConfig::kDefaultMaxIterations);
  EXPECT_EQ(planes.axis_tolerance_deg, PlaneRemovalConfig::kDefaultAxisToleranceDeg);
  EXPECT_EQ(planes.floor_max_height_m, PlaneRemovalConfig::kDefaultFloorMaxHeightM);
  EXPECT_EQ(planes.min_floor_points, PlaneRemovalConfig::kDefaultMinFloorPoints);
  EXPECT_EQ(planes.min_support_points, PlaneRemovalConfig::kDefaultMinSupportPoints);
  EXPECT_EQ(planes.min_wall_points, PlaneRemovalConfig::kDefaultMinWallPoints);
  EXPECT_EQ(planes.max_planes, PlaneRemovalConfig::kDefaultMaxPlanes);
  EXPECT_EQ(planes.component_tolerance_m, PlaneRemovalConfig::kDefaultComponentToleranceM);
  EXPECT_EQ(planes.min_piece_points, PlaneRemovalConfig::kDefaultMinPiecePoints);
  EXPECT_EQ(planes.min_piece_width_m, PlaneRemovalConfig::kDefaultMinPieceWidthM);
  EXPECT_EQ(planes.min_piece_fill, PlaneRemovalConfig::kDefaultMinPieceFill);
  EXPECT_EQ(m.preprocess.outliers.enabled, OutlierRemovalConfig::kDefaultEnabled);
  EXPECT_EQ(m.preprocess.outliers.mean_k, OutlierRemovalConfig::kDefaultMeanK);
  EXPECT_EQ(m.preprocess.outliers.stddev_mul, OutlierRemovalConfig::kDefaultStddevMul);
  EXPECT_EQ(m.clustering.tolerance_m, ClusterConfig::kDefaultToleranceM);
  EXPECT_EQ(m.clustering.min_points, ClusterConfig::kDefaultMinPoints);
  EXPECT_EQ(m.clustering.max_points, ClusterConfig::kDefaultMaxPoints);
  EXPECT_EQ(m.assignment.min_inside_fraction, AssignmentConfig::kDefaultMinInsideFraction);
  EXPECT_EQ(m.assignment.min_observation_points, AssignmentConfig::kDefaultMinObservationPoints);
  EXPECT_EQ(m.assignment.piece_depth_margin_m, AssignmentConfig::kDefaultPieceDepthMarginM);
  EXPECT_EQ(m.association.merge_voxel_leaf_m, AssociationConfig::kDefaultMergeVoxelLeafM);
  EXPECT_EQ(m.evidence.min_observation_fraction, EvidenceConfig::kDefaultMinObservationFraction);
  EXPECT_EQ(m.evidence.min_support_ratio, EvidenceConfig::kDefaultMinSupportRatio);
  EXPECT_EQ(m.evidence.surface_tolerance_m, EvidenceConfig::kDefaultSurfaceToleranceM);
  EXPECT_TRUE(m.refinement.enabled);
  EXPECT_EQ(m.refinement.max_merges, RefinementConfig::kDefaultMaxMerges);
  EXPECT_EQ(m.refinement.clustering.min_points, ClusterConfig::kDefaultMinPoints);
  EXPECT_EQ(m.existence.defaults.window_size, LikelihoodConfig::kDefaultWindowSize);
  EXPECT_EQ(m.existence.defaults.scale, LikelihoodConfig::kDefaultScale);
  EXPECT_EQ(m.existence.defaults.delete_below, LikelihoodConfig::kDefaultDeleteBelow);
  EXPECT_EQ(m.existence.defaults.detection_probability, LikelihoodConfig::kDefaultDetectionProbability);
  EXPECT_EQ(m.existence.defaults.confirm_above, LikelihoodConfig::kDefaultConfirmAbove);
  EXPECT_EQ(m.association.min_merge_cover, AssociationConfig::kDefaultMinMergeCover);
  EXPECT_TRUE(m.flat_objects.enabled);
  EXPECT_EQ(m.flat_objects.min_plane_fraction, FlatObjectConfig::kDefaultMinPlaneFraction);
  EXPECT_EQ(m.flat_objects.max_height_m, FlatObjectConfig::kDefaultMaxHeightM);
  EXPECT_TRUE(m.walls.enabled);
  EXPECT_EQ(m.walls.seen_through_frames, WallMemoryConfig::kDefaultSeenThroughFrames);
  EXPECT_EQ(m.walls.seen_through_margin_m, WallMemoryConfig::kDefaultSeenThroughMarginM);
  EXPECT_EQ(m.walls.max_walls, WallMemoryConfig::kDefaultMaxWalls);
  EXPECT_EQ(m.walls.behind_bands, WallMemoryConfig::kDefaultBehindBands);
  EXPECT_TRUE(m.existence.per_class.empty());
  EXPECT_EQ(m.visibility.occlusion_margin_m, VisibilityConfig::kDefaultOcclusionMarginM);
  EXPECT_EQ(m.visibility.min_visible_fraction, VisibilityConfig::kDefaultMinVisibleFraction);
  EXPECT_EQ(m.visibility.max_samples, VisibilityConfig::kDefaultMaxSamples);
  EXPECT_EQ(c.on.min_footprint_inside, OnConfig::kDefaultMinFootprintInside);
  EXPECT_EQ(c.on.max_gap_m, OnConfig::kDefaultMaxGapM);
  EXPECT_FALSE(c.label_table.has_value());
  EXPECT_TRUE(m.labels.isSupportClass("Table")) << "no [labels]: LabelPolicy::defaults()";
  EXPECT_TRUE(m.labels.canAssociate("Couch", "Chair"));
  EXPECT_FALSE(parsed->show_help || parsed->show_version || parsed->print_config);
}

TEST(ConfigTable, ListsTheDefaultsAsTheHelpShowsThem) {
  const ServerConfig defaults;
  EXPECT_EQ(valueOf(defaults, "mapper.preprocess.voxel_leaf_m"), "0.02");
  EXPECT_EQ(valueOf(defaults, "server.grpc_address"), "\"127.0.0.1:50051\"");
  EXPECT_EQ(valueOf(defaults, "server.max_message_bytes"), std::to_string(ServerConfig::kDefaultMaxMessageBytes));
  EXPECT_EQ(valueOf(defaults, "mapper.existence.window_size"), "30");
  EXPECT_EQ(valueOf(defaults, "mapper.preprocess.outliers.enabled"), "false");
  EXPECT_EQ(valueOf(defaults, "mapper.limits.rigid_tolerance"), "0.001");
  EXPECT_EQ(valueOf(defaults, "server.keepalive_time_s"), "30.0") << "a NUM always reads back as a float";
}

TEST(ConfigTable, NamesAreUniqueAndCoverEveryComponent) {
  const ServerConfig defaults;
  const std::vector<ParamInfo> params = listParameters(defaults);
  std::set<std::string> names;
  for (const ParamInfo& p : params) {
    EXPECT_TRUE(names.insert(p.name).second) << "listed twice: " << p.name;
    EXPECT_FALSE(p.description.empty()) << p.name;
    EXPECT_THAT(std::set<std::string>({"NUM", "INT", "UINT", "BOOL", "STRING"}), ::testing::Contains(p.type));
  }
  for (const char* section :
       {"server.", "mapper.limits.", "mapper.preprocess.", "mapper.preprocess.planes.", "mapper.preprocess.outliers.",
        "mapper.clustering.", "mapper.assignment.", "mapper.association.", "mapper.flat_objects.", "mapper.walls.",
        "mapper.evidence.",
        "mapper.refinement.",
        "mapper.refinement.clustering.", "mapper.existence.", "mapper.visibility.", "on.", "tls."}) {
    EXPECT_TRUE(std::any_of(names.begin(), names.end(), [&](const std::string& n) { return n.starts_with(section); }))
        << "no parameter in " << section;
  }
  // Every field of the engine structs MapperConfig holds, counted from the
  // headers: limits 5, preprocess 3 + planes 14 + outliers 4, clustering 3,
  // assignment 5, association 2, flat objects 3, walls 5, evidence 3,
  // refinement 2 + clustering 3, existence 8, visibility 3; plus server 25,
  // query limits 4, auth 1, tls 3 and on 2.
  EXPECT_EQ(params.size(), 5u + 21u + 3u + 5u + 2u + 3u + 5u + 3u + 5u + 8u + 3u + 25u + 4u + 1u + 3u + 2u);
}

// Setting each parameter through the file changes exactly its own value: no
// parameter is missing its field or wired to another one's.
TEST(ConfigTable, EveryParameterReachesItsOwnField) {
  const ServerConfig defaults;
  const auto before = valuesOf(defaults);
  for (const ParamInfo& p : listParameters(defaults)) {
    ServerConfig config;
    const std::string value = otherValue(p);
    const Status s = applyToml(p.name + " = " + value + "\n", "semmapd.toml", config);
    ASSERT_TRUE(s.ok()) << p.name << ": " << s;
    auto after = valuesOf(config);
    EXPECT_EQ(after[p.name], value) << p.name;
    after[p.name] = before.at(p.name);
    EXPECT_EQ(after, before) << "setting " << p.name << " changed another parameter";
  }
}

// ---------------------------------------------------------------------------
// File and flags

TEST(ConfigFile, SectionsDottedKeysAndInlineTablesAllWork) {
  ServerConfig config;
  const Status s = applyToml(R"(
mapper.clustering.min_points = 40
on = { max_gap_m = 0.2 }

[server]
grpc_address = "0.0.0.0:6000"
queue_capacity = 4

[mapper.preprocess]
voxel_leaf_m = 1          # an integer is a fine number
planes.max_planes = 3

[mapper.preprocess.outliers]
enabled = true
)",
                             "semmapd.toml", config);
  ASSERT_TRUE(s.ok()) << s;
  EXPECT_EQ(config.grpc_address, "0.0.0.0:6000");
  EXPECT_EQ(config.queue_capacity, 4u);
  EXPECT_EQ(config.mapper.preprocess.voxel_leaf_m, 1.0);
  EXPECT_EQ(config.mapper.preprocess.planes.max_planes, 3);
  EXPECT_TRUE(config.mapper.preprocess.outliers.enabled);
  EXPECT_EQ(config.mapper.clustering.min_points, 40);
  EXPECT_EQ(config.on.max_gap_m, 0.2);
  EXPECT_EQ(config.log_level, ServerConfig::kDefaultLogLevel) << "keys the file leaves out keep their value";
}

TEST(ConfigFlags, BothFlagFormsAndShortFlags) {
  const auto eq = parse({"--mapper.preprocess.voxel_leaf_m=0.01", "--grpc=0.0.0.0:7000", "--log-level", "debug",
                         "--auth.allow_insecure_remote=true"});
  ASSERT_TRUE(eq.ok()) << eq.status();
  EXPECT_EQ(eq->config.mapper.preprocess.voxel_leaf_m, 0.01);
  EXPECT_EQ(eq->config.grpc_address, "0.0.0.0:7000");
  EXPECT_EQ(eq->config.log_level, "debug");

  const auto space = parse({"--mapper.preprocess.voxel_leaf_m", "0.01", "--grpc", "[::]:7001",
                            "--server.max_message_bytes", "1024", "--mapper.refinement.enabled", "false",
                            "--auth.allow_insecure_remote", "true"});
  ASSERT_TRUE(space.ok()) << space.status();
  EXPECT_EQ(space->config.mapper.preprocess.voxel_leaf_m, 0.01);
  EXPECT_EQ(space->config.grpc_address, "[::]:7001");
  EXPECT_EQ(space->config.max_message_bytes, 1024u);
  EXPECT_FALSE(space->config.mapper.refinement.enabled);

  const auto db = parse({"--db", "/var/lib/semmap/maps.db"});
  ASSERT_TRUE(db.ok()) << db.status();
  EXPECT_EQ(db->config.db_path, "/var/lib/semmap/maps.db");

  const auto later = parse({"--log-level=warn", "--server.log_level=error"});
  ASSERT_TRUE(later.ok()) << later.status();
  EXPECT_EQ(later->config.log_level, "error") << "a later flag wins";

  const auto negative = parse({"--mapper.visibility.occlusion_margin_m", "-0", "--on.max_gap_m", "1e-1"});
  ASSERT_TRUE(negative.ok()) << negative.status();
  EXPECT_EQ(negative->config.on.max_gap_m, 0.1) << "a value may start with '-' and use an exponent";
}

TEST(ConfigFlags, HelpVersionAndPrintConfig) {
  for (const char* help : {"--help", "-h"}) {
    const auto r = parse({"--no-such-flag", help});
    ASSERT_TRUE(r.ok()) << help << " must work whatever else is on the line: " << r.status();
    EXPECT_TRUE(r->show_help);
  }
  const auto version = parse({"--version"});
  ASSERT_TRUE(version.ok());
  EXPECT_TRUE(version->show_version);
  EXPECT_FALSE(version->show_help);

  const auto print = parse({"--print-config", "--grpc", "127.0.0.1:0"});
  ASSERT_TRUE(print.ok()) << print.status();
  EXPECT_TRUE(print->print_config);
  EXPECT_EQ(print->config.grpc_address, "127.0.0.1:0");
  EXPECT_THAT(parseError({"--print-config=yes"}), HasSubstr("--print-config: takes no value"));
}

TEST(ConfigPrecedence, FileFirstWhereverConfigStandsThenFlags) {
  const TempFile file(R"(
[server]
log_level = "warn"
grpc_address = "0.0.0.0:9000"
[mapper.preprocess]
voxel_leaf_m = 0.05
max_range_m = 3.5
)");
  const auto r = parse({"--mapper.preprocess.voxel_leaf_m=0.01", "--config", file.path(), "--log-level", "debug",
                        "--auth.allow_insecure_remote=true"});
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(r->config.mapper.preprocess.voxel_leaf_m, 0.01) << "a flag before --config still overrides the file";
  EXPECT_EQ(r->config.log_level, "debug");
  EXPECT_EQ(r->config.mapper.preprocess.max_range_m, 3.5) << "the file's other values stay";
  EXPECT_EQ(r->config.grpc_address, "0.0.0.0:9000");

  const auto only_file = parse({"--config=" + file.path(), "--auth.allow_insecure_remote=true"});
  ASSERT_TRUE(only_file.ok()) << only_file.status();
  EXPECT_EQ(only_file->config.mapper.preprocess.voxel_leaf_m, 0.05);
  EXPECT_EQ(only_file->config.log_level, "warn");
}

// ---------------------------------------------------------------------------
// Errors

TEST(ConfigErrors, WrongTypeNamesSourceKeyAndValue) {
  EXPECT_THAT(
      applyError("[mapper.preprocess]\nvoxel_leaf_m = \"abc\"\n"),
      HasSubstr("semmapd.toml: mapper.preprocess.voxel_leaf_m: expected a number, got string \"abc\" (line 2)"));
  EXPECT_THAT(applyError("mapper.clustering.min_points = 2.5"),
              HasSubstr("mapper.clustering.min_points: expected an integer, got float 2.5"));
  EXPECT_THAT(applyError("mapper.refinement.enabled = \"yes\""),
              HasSubstr("mapper.refinement.enabled: expected true or false, got string \"yes\""));
  EXPECT_THAT(applyError("server.grpc_address = 50051"),
              HasSubstr("server.grpc_address: expected a string, got integer 50051"));
  EXPECT_THAT(applyError("server.queue_capacity = [1, 2]"),
              HasSubstr("server.queue_capacity: expected a non-negative integer, got an array"));
  EXPECT_THAT(applyError("mapper.preprocess.voxel_leaf_m = inf"), HasSubstr("expected a finite number, got float inf"));
  EXPECT_THAT(applyError("mapper.preprocess = 3"), HasSubstr("mapper.preprocess: expected a table, got integer 3"));

  EXPECT_THAT(parseError({"--mapper.preprocess.voxel_leaf_m=abc"}),
              HasSubstr("--mapper.preprocess.voxel_leaf_m: expected a number, got \"abc\""));
  EXPECT_THAT(parseError({"--mapper.preprocess.voxel_leaf_m=0.02m"}), HasSubstr("expected a number, got \"0.02m\""));
  EXPECT_THAT(parseError({"--mapper.clustering.min_points", "2.5"}),
              HasSubstr("--mapper.clustering.min_points: expected an integer, got \"2.5\""));
  EXPECT_THAT(parseError({"--mapper.refinement.enabled=1"}), HasSubstr("expected true or false, got \"1\""));
  EXPECT_THAT(parseError({"--on.max_gap_m=nan"}), HasSubstr("--on.max_gap_m: expected a finite number"));
}

TEST(ConfigErrors, NegativeCountsAndOutOfRangeIntegers) {
  EXPECT_THAT(applyError("server.queue_capacity = -1"),
              HasSubstr("server.queue_capacity: expected a non-negative integer, got integer -1"));
  EXPECT_THAT(parseError({"--mapper.limits.max_detections=-5"}),
              HasSubstr("--mapper.limits.max_detections: expected a non-negative integer, got \"-5\""));
  EXPECT_THAT(applyError("mapper.clustering.max_points = 3000000000"),
              HasSubstr("mapper.clustering.max_points: integer 3000000000 is out of range -2147483648..2147483647"));
  EXPECT_THAT(parseError({"--mapper.clustering.max_points=3000000000"}),
              HasSubstr("--mapper.clustering.max_points: integer \"3000000000\" is out of range"));
  EXPECT_THAT(parseError({"--server.watch_history_events=99999999999999999999999"}), HasSubstr("is out of range"));
  EXPECT_THAT(parseError({"--on.max_gap_m=1e999"}), HasSubstr("--on.max_gap_m: number \"1e999\" is out of range"));
}

TEST(ConfigErrors, UnknownKeysAndFlagsSuggestTheName) {
  const std::string key = applyError("[mapper.preprocess]\nvoxl_leaf_m = 0.01\n");
  EXPECT_THAT(key, HasSubstr("semmapd.toml: unknown key 'mapper.preprocess.voxl_leaf_m'"));
  EXPECT_THAT(key, HasSubstr("line 2"));
  EXPECT_THAT(key, HasSubstr("did you mean 'mapper.preprocess.voxel_leaf_m'?"));
  EXPECT_THAT(key, HasSubstr("see semmapd --help"));
  EXPECT_THAT(applyError("[mapper.bogus_component]\nx = 1\n"), HasSubstr("unknown key 'mapper.bogus_component.x'"));
  EXPECT_THAT(applyError("[mapper.nothing_here]\n"), HasSubstr("unknown key 'mapper.nothing_here'"));

  const std::string flag = parseError({"--queue-capacity", "8"});
  EXPECT_THAT(flag, HasSubstr("--queue-capacity: unknown flag"));
  EXPECT_THAT(flag, HasSubstr("did you mean --server.queue_capacity?"));
  EXPECT_THAT(
      parseError({"--mapper.preprocess.voxl_leaf_m=0.01"}),
      HasSubstr("--mapper.preprocess.voxl_leaf_m: unknown flag (did you mean --mapper.preprocess.voxel_leaf_m?"));
  EXPECT_THAT(parseError({"--frobnicate"}), HasSubstr("--frobnicate: unknown flag (see semmapd --help)"));
  EXPECT_THAT(parseError({"-v"}), HasSubstr("-v: unknown flag"));
  EXPECT_THAT(parseError({"map.toml"}), HasSubstr("unexpected argument \"map.toml\""));
  EXPECT_THAT(parseError({"--grpc"}), HasSubstr("--grpc: missing value"));
  EXPECT_THAT(parseError({"--labels.support_classes=Table"}), HasSubstr("set in the config file only"));
  EXPECT_THAT(parseError({"--print-config="}), HasSubstr("--print-config: takes no value"));
  EXPECT_THAT(parseError({"--mapper.existence.per_class.a,b.window_size=30"}),
              HasSubstr("a class name with a comma is set in the config file only"));
}

TEST(ConfigErrors, SyntaxErrorsGiveLineAndColumn) {
  const std::string m = applyError("[server]\nqueue_capacity = = 3\n");
  EXPECT_THAT(m, HasSubstr("semmapd.toml: TOML syntax error at line 2, column"));
  EXPECT_THAT(applyError("[server\n"), HasSubstr("TOML syntax error at line 1"));
}

TEST(ConfigErrors, FilesThatCannotBeRead) {
  const std::string missing = "/nonexistent/dir/semmapd.toml";
  const std::string m = parseError({"--config", missing});
  EXPECT_THAT(m, HasSubstr("--config " + missing + ": cannot read the file"));
  EXPECT_THAT(m, HasSubstr("No such file or directory"));

  const TempFile file("");
  const std::string dir = std::filesystem::path(file.path()).parent_path().string();
  EXPECT_THAT(parseError({"--config", dir}), HasSubstr("is a directory"));
  EXPECT_THAT(parseError({"--config", file.path(), "--config", file.path()}), HasSubstr("given more than once"));

  const TempFile bad("[mapper.preprocess]\nvoxel_leaf_m = \"abc\"\n", "bad.toml");
  EXPECT_THAT(parseError({"--config", bad.path()}),
              HasSubstr(bad.path() + ": mapper.preprocess.voxel_leaf_m: expected a number"));
}

TEST(ConfigErrors, TheFirstErrorInTheFileIsReported) {
  const std::string m = applyError("[server]\nqueue_capacity = \"x\"\n[mapper.preprocess]\nvoxel_leaf_m = \"y\"\n");
  EXPECT_THAT(m, HasSubstr("server.queue_capacity"));
  EXPECT_THAT(m, HasSubstr("(line 2)"));
}

TEST(ConfigErrors, RejectedDocumentChangesNothing) {
  ServerConfig config;
  config.queue_capacity = 3;
  const Status s = applyToml("server.queue_capacity = 7\nmapper.preprocess.voxel_leaf_m = \"x\"\n", "f", config);
  EXPECT_FALSE(s.ok());
  EXPECT_EQ(config.queue_capacity, 3u);
}

// ---------------------------------------------------------------------------
// Validation

TEST(ConfigValidate, AddressNeedsHostAndPortInRange) {
  EXPECT_THAT(parseError({"--grpc", "127.0.0.1:70000"}),
              HasSubstr("server.grpc_address: port 70000 is outside 0..65535"));
  EXPECT_THAT(parseError({"--grpc", "localhost"}), HasSubstr("server.grpc_address: \"localhost\" is not HOST:PORT"));
  EXPECT_THAT(parseError({"--grpc", ":50051"}), HasSubstr("is not HOST:PORT"));
  EXPECT_THAT(parseError({"--grpc", "host:http"}), HasSubstr("is not HOST:PORT"));
  EXPECT_THAT(parseError({"--grpc", "::1:50051"}), HasSubstr("is not HOST:PORT")) << "IPv6 needs brackets";
  for (const char* ok : {"127.0.0.1:0", "localhost:65535", "[::]:50051", "[::1]:1", "robot-7.lan:50051"}) {
    const auto r = parse({"--grpc", ok, "--auth.allow_insecure_remote=true"});
    EXPECT_TRUE(r.ok()) << ok << ": " << r.status();
  }
}

TEST(ConfigValidate, LogLevelMustBeKnown) {
  const std::string m = parseError({"--log-level", "verbose"});
  EXPECT_THAT(m, HasSubstr("server.log_level: \"verbose\" is not one of trace, debug, info, warn, error, off"));
  ServerConfig config;
  config.log_level = "INFO";
  EXPECT_FALSE(config.validate().ok()) << "levels are lower case, as spdlog reads them";
  for (const char* level : {"trace", "debug", "info", "warn", "error", "off"}) {
    config.log_level = level;
    EXPECT_TRUE(config.validate().ok()) << level;
  }
}

TEST(ConfigValidate, GrpcMemoryIsFourLargestMessagesUnlessSet) {
  ServerConfig config;
  config.max_message_bytes = 1024;
  EXPECT_EQ(config.grpcMemoryBytes(), 4096u);
  config.grpc_memory_bytes = 2048;
  EXPECT_TRUE(config.validate().ok());
  EXPECT_EQ(config.grpcMemoryBytes(), 2048u);
}

TEST(ConfigValidate, BadValuesAreRejectedWithTheFieldNamed) {
  EXPECT_THAT(parseError({"--server.queue_capacity=0"}), HasSubstr("server.queue_capacity must be > 0"));
  EXPECT_THAT(parseError({"--server.max_message_bytes=0"}), HasSubstr("server.max_message_bytes must be in 1.."));
  EXPECT_THAT(parseError({"--server.max_message_bytes=4294967296"}), HasSubstr("gRPC's limit is an int"));
  EXPECT_THAT(parseError({"--server.max_message_bytes=1024", "--server.grpc_memory_bytes=2047"}),
              HasSubstr("server.grpc_memory_bytes must be 0 (4 x max_message_bytes) or at least 2 x"));
  EXPECT_THAT(parseError({"--server.keepalive_time_s=0"}), HasSubstr("server.keepalive_time_s must be > 0"));
  EXPECT_THAT(parseError({"--server.shutdown_grace_s=-1"}), HasSubstr("server.shutdown_grace_s must be > 0"));
  EXPECT_THAT(parseError({"--server.default_map="}), HasSubstr("server.default_map must not be empty"));
  EXPECT_THAT(parseError({"--mapper.preprocess.voxel_leaf_m=0"}),
              HasSubstr("mapper.preprocess: voxel_leaf_m must be >= 0.001 m"));
  EXPECT_THAT(parseError({"--mapper.preprocess.planes.axis_tolerance_deg=50"}),
              HasSubstr("mapper.preprocess: planes.axis_tolerance_deg must be in (0, 45)"));
  EXPECT_THAT(parseError({"--mapper.clustering.min_points=0"}), HasSubstr("mapper.clustering: need 1 <= min_points"));
  EXPECT_THAT(parseError({"--mapper.refinement.clustering.tolerance_m=0"}),
              HasSubstr("mapper.refinement: clustering: tolerance_m must be >= 0.001 m"));
  EXPECT_THAT(parseError({"--mapper.limits.max_detections=0"}), HasSubstr("mapper.limits: "));
  EXPECT_THAT(parseError({"--mapper.existence.detection_probability=1"}),
              HasSubstr("mapper.existence: likelihood: detection_probability must be in (0, 1)"));
  EXPECT_THAT(parseError({"--on.min_footprint_inside=1.5"}), HasSubstr("on: min_footprint_inside must be in (0, 1]"));
  EXPECT_THAT(parseError({"--mapper.visibility.max_samples=0"}), HasSubstr("mapper.visibility: max_samples"));

  const TempFile file("[mapper.evidence]\nmin_support_ratio = 2.0\n");
  EXPECT_THAT(parseError({"--config", file.path()}), HasSubstr("mapper.evidence: min_support_ratio must be in [0, 1]"));
}

// ---------------------------------------------------------------------------
// Per-class existence overrides

TEST(ConfigErrors, AKeyOfAnEarlierReleaseSaysWhatReplacedIt) {
  ServerConfig config;
  const Status s = applyToml("[mapper.existence]\nmin_observations = 10\n", "old.toml", config);
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(s.message()), HasSubstr("unknown key 'mapper.existence.min_observations'"));
  EXPECT_THAT(std::string(s.message()), HasSubstr("removed: the existence filter decides deletion now"));
  EXPECT_THAT(parseError({"--mapper.existence.per_class.Chair.min_observations=5"}),
              HasSubstr("--mapper.existence.per_class.Chair.min_observations: removed: the existence filter"));
}

TEST(ConfigLabels, SizeLimitsNeedTwoPositiveNumbers) {
  ServerConfig config;
  const Status bad = applyToml("[labels]\nsize_limits = { Mug = [0.3] }\n", "semmapd.toml", config);
  EXPECT_THAT(std::string(bad.message()), HasSubstr("labels.size_limits.Mug: expected [max_extent_m, max_height_m]"));
  const Status negative = applyToml("[labels]\nsize_limits = { Mug = [0.3, -1] }\n", "semmapd.toml", config);
  EXPECT_EQ(negative.code(), StatusCode::kInvalidArgument);
  ASSERT_TRUE(applyToml("[labels]\nsize_limits = { Mug = [0.3, 1] }\n", "semmapd.toml", config).ok());
  ASSERT_NE(config.mapper.labels.sizeLimit("mug"), nullptr);
  EXPECT_EQ(config.mapper.labels.sizeLimit("mug")->max_height_m, 1.0);
}

TEST(ConfigPerClass, OverridesApplyToTheirClassOnly) {
  ServerConfig config;
  const Status s = applyToml(R"(
[mapper.existence]
window_size = 20

[mapper.existence.per_class.Chair]
delete_below = 0.15
detection_probability = 0.4

[mapper.existence.per_class."Coffee cup"]
window_size = 8
confirm_above = 0.9
)",
                             "semmapd.toml", config);
  ASSERT_TRUE(s.ok()) << s;
  const ExistenceConfig& e = config.mapper.existence;
  ASSERT_EQ(e.per_class.size(), 2u);
  const LikelihoodConfig& chair = e.forLabel("chair");
  EXPECT_EQ(chair.delete_below, 0.15);
  EXPECT_EQ(chair.detection_probability, 0.4);
  EXPECT_EQ(chair.window_size, 20) << "keys a class leaves out come from [mapper.existence]";
  EXPECT_EQ(chair.scale, LikelihoodConfig::kDefaultScale);
  EXPECT_EQ(e.forLabel("Coffee cup").window_size, 8);
  EXPECT_EQ(e.forLabel("Mug").window_size, 20) << "other classes use the defaults";
  EXPECT_EQ(e.forLabel("Mug").delete_below, LikelihoodConfig::kDefaultDeleteBelow);
  EXPECT_TRUE(config.validate().ok()) << config.validate();
}

TEST(ConfigPerClass, FlagsOverrideOrAddAClass) {
  const TempFile file("[mapper.existence.per_class.Chair]\ndelete_below = 0.15\nwindow_size = 12\n");
  const auto r = parse({"--config", file.path(), "--mapper.existence.per_class.chair.window_size=15",
                        "--mapper.existence.per_class.Table.scale", "0.9", "--mapper.existence.window_size=25"});
  ASSERT_TRUE(r.ok()) << r.status();
  const ExistenceConfig& e = r->config.mapper.existence;
  ASSERT_EQ(e.per_class.size(), 2u) << "'chair' is the file's 'Chair'";
  EXPECT_EQ(e.forLabel("Chair").window_size, 15);
  EXPECT_EQ(e.forLabel("Chair").delete_below, 0.15);
  EXPECT_EQ(e.forLabel("Table").scale, 0.9);
  EXPECT_EQ(e.forLabel("Table").window_size, 25)
      << "a new class starts from the defaults the flags set, wherever they stand";
  EXPECT_EQ(valueOf(r->config, "mapper.existence.per_class.Table.scale"), "0.9");
}

TEST(ConfigPerClass, ErrorsNameTheClassAndKey) {
  EXPECT_THAT(applyError("[mapper.existence.per_class.Chair]\nwindow = 5\n"),
              HasSubstr("unknown key 'mapper.existence.per_class.Chair.window'"));
  EXPECT_THAT(applyError("[mapper.existence.per_class.Chair]\nwindow_size = 5.5\n"),
              HasSubstr("mapper.existence.per_class.Chair.window_size: expected an integer, got float 5.5"));
  EXPECT_THAT(applyError("mapper.existence.per_class.Chair = 3\n"),
              HasSubstr("mapper.existence.per_class.Chair: expected a table"));
  EXPECT_THAT(applyError("[mapper.existence.per_class.\" \"]\nscale = 1.0\n"), HasSubstr("the class name is empty"));
  EXPECT_THAT(applyError("[mapper.existence.per_class.Chair]\nscale = 1.0\n[mapper.existence.per_class.chair]\n"
                         "scale = 2.0\n"),
              HasSubstr("compare case-insensitively"));
  EXPECT_THAT(parseError({"--mapper.existence.per_class.Chair.window_sise=5"}),
              HasSubstr("did you mean --mapper.existence.per_class.Chair.window_size?"));
  EXPECT_THAT(parseError({"--mapper.existence.per_class.Chair.window_size=0"}),
              HasSubstr("mapper.existence.per_class.Chair: likelihood: window_size must be >= 1"));
}

// ---------------------------------------------------------------------------
// Labels

TEST(ConfigLabels, ALabelsTableReplacesTheDefaults) {
  ServerConfig config;
  const Status s = applyToml(R"(
[labels]
association_groups = [["Couch", "Sofa"], ["Bin", "Trash can"]]
synonyms = { cup = ["Mug", "Coffee cup"], "waste bin" = ["Bin", "Trash can"] }
support_classes = ["Workbench"]
)",
                             "semmapd.toml", config);
  ASSERT_TRUE(s.ok()) << s;
  const LabelPolicy& labels = config.mapper.labels;
  EXPECT_TRUE(labels.isSupportClass("workbench"));
  EXPECT_FALSE(labels.isSupportClass("Table")) << "the defaults are replaced, not extended";
  EXPECT_TRUE(labels.canAssociate("Sofa", "Couch"));
  EXPECT_FALSE(labels.canAssociate("Couch", "Chair")) << "a default group";
  EXPECT_TRUE(labels.matchesQuery("Waste bin", "Trash can"));
  EXPECT_TRUE(labels.matchesQuery("cup", "Coffee cup"));
  EXPECT_FALSE(labels.matchesQuery("table", "Desk")) << "a default synonym";
  ASSERT_TRUE(config.label_table.has_value());
  EXPECT_EQ(config.label_table->support_classes, std::vector<std::string>{"Workbench"});
  EXPECT_EQ(config.label_table->synonyms.at("waste bin"), (std::vector<std::string>{"Bin", "Trash can"}));

  ServerConfig partial;
  ASSERT_TRUE(applyToml("[labels]\nsupport_classes = [\"Shelf\"]\n", "f", partial).ok());
  EXPECT_TRUE(partial.mapper.labels.isSupportClass("Shelf"));
  EXPECT_FALSE(partial.mapper.labels.canAssociate("Couch", "Chair")) << "omitted keys are empty";
}

TEST(ConfigLabels, BadLabelTablesAreRejected) {
  EXPECT_THAT(applyError("[labels]\nsupport_classes = \"Table\"\n"),
              HasSubstr("labels.support_classes: expected an array of labels, got string \"Table\""));
  EXPECT_THAT(applyError("[labels]\nassociation_groups = [[\"Chair\", 3]]\n"),
              HasSubstr("labels.association_groups[0][1]: expected a label, got integer 3"));
  EXPECT_THAT(applyError("[labels]\nsynonyms = { cup = [\"\"] }\n"), HasSubstr("labels.synonyms.cup[0]"));
  EXPECT_THAT(applyError("[labels]\ngroups = []\n"), HasSubstr("unknown key 'labels.groups'"));
  EXPECT_THAT(applyError("labels = 1\n"), HasSubstr("labels: expected a table"));
}

// ---------------------------------------------------------------------------
// toToml and helpText

TEST(ConfigToml, RoundTripGivesBackEveryValue) {
  // Every parameter changed, two per-class overrides (one needs quoting), labels.
  const ServerConfig defaults;
  std::string changes;
  for (const ParamInfo& p : listParameters(defaults)) changes += p.name + " = " + otherValue(p) + "\n";
  ServerConfig original;
  ASSERT_TRUE(applyToml(changes, "changes", original).ok());
  ASSERT_TRUE(applyToml(R"(
[mapper.existence.per_class.Chair]
delete_below = 0.15
[mapper.existence.per_class."Coffee cup"]
window_size = 7
confirm_above = 0.9
scale = 0.1
[labels]
association_groups = [["Couch", "Chair"], ["Mug", "Coffee \"cup\""]]
synonyms = { cup = ["Mug", "Coffee cup"], "coffee machine" = ["Coffeemaker"] }
support_classes = ["Table", "Desk"]
size_limits = { Mug = [0.3, 0.4], "Remote control" = [0.45, 0.25] }
)",
                        "more", original)
                  .ok());
  original.mapper.preprocess.voxel_leaf_m = 0.1 + 0.2;  // not the shortest decimal of anything typed
  original.default_map = "lab \\ 2\t\"east\"";

  const std::string text = toToml(original);
  ServerConfig back;
  const Status s = applyToml(text, "printed", back);
  ASSERT_TRUE(s.ok()) << s << "\n" << text;
  EXPECT_EQ(valuesOf(back), valuesOf(original));
  EXPECT_EQ(back.mapper.preprocess.voxel_leaf_m, 0.1 + 0.2);
  EXPECT_EQ(back.default_map, original.default_map);
  ASSERT_EQ(back.mapper.existence.per_class.size(), 2u);
  EXPECT_EQ(back.mapper.existence.forLabel("Chair").delete_below, 0.15);
  EXPECT_EQ(back.mapper.existence.forLabel("Chair").window_size, 12345);
  EXPECT_EQ(back.mapper.existence.forLabel("Coffee cup").scale, 0.1);
  EXPECT_EQ(back.label_table, original.label_table);
  EXPECT_TRUE(back.mapper.labels.canAssociate("couch", "chair"));
  EXPECT_TRUE(back.mapper.labels.matchesQuery("coffee machine", "Coffeemaker"));
  ASSERT_NE(back.mapper.labels.sizeLimit("remote control"), nullptr);
  EXPECT_EQ(*back.mapper.labels.sizeLimit("remote control"), (SizeLimit{0.45, 0.25}));
  EXPECT_EQ(back.mapper.labels.sizeLimit("Chair"), nullptr) << "a [labels] table replaces the built-in limits";
  EXPECT_EQ(toToml(back), text);
}

TEST(ConfigToml, DefaultsPrintAsAValidDocumentWithACommentPerParameter) {
  const ServerConfig defaults;
  const std::string text = toToml(defaults);
  ServerConfig back;
  ASSERT_TRUE(applyToml(text, "printed", back).ok()) << text;
  EXPECT_EQ(valuesOf(back), valuesOf(defaults));
  EXPECT_FALSE(back.label_table.has_value()) << "no [labels] table: the built-in policy stays";
  EXPECT_TRUE(back.mapper.labels.isSupportClass("Table"));

  EXPECT_THAT(text, HasSubstr("[mapper.preprocess.planes]\n"));
  EXPECT_THAT(text, HasSubstr("# voxel grid leaf size, m [NUM, default 0.02]\nvoxel_leaf_m = 0.02\n"));
  std::istringstream lines(text);
  std::string previous, line;
  std::size_t assignments = 0;
  while (std::getline(lines, line)) {
    if (line.find(" = ") != std::string::npos && !line.starts_with("#")) {
      ++assignments;
      EXPECT_TRUE(previous.starts_with("# ")) << "no comment above: " << line;
    }
    previous = line;
  }
  EXPECT_EQ(assignments, listParameters(defaults).size());
}

TEST(ConfigToml, FlagValuesThatAreNotUtf8AreRefusedSoThatPrintConfigReadsBack) {
  // Found by tests/fuzz (config): a string flag took any bytes, and
  // --print-config then wrote a file that semmapd could not read ("invalid
  // utf-8 sequence"). The fuzzer's input, as flags.
  auto bytes = parse({"--db", "o\x8c\x97\x86\xa0\x93\x96\x92\x92ts.max_ids=5"});
  EXPECT_EQ(bytes.status().code(), StatusCode::kInvalidArgument);
  EXPECT_THAT(bytes.status().message(), HasSubstr("--db: expected UTF-8 text"));

  auto text = parse({"--db", "K\xC3\xBC" "che.db", "--server.default_map=kitchen"});
  ASSERT_TRUE(text.ok()) << text.status();
  ServerConfig back;
  const std::string printed = toToml(text->config);
  ASSERT_TRUE(applyToml(printed, "printed", back).ok()) << printed;
  EXPECT_EQ(back.db_path, "K\xC3\xBC" "che.db");
  EXPECT_EQ(valuesOf(back), valuesOf(text->config));
}

TEST(ConfigHelp, MentionsEveryParameterWithItsDefault) {
  const std::string help = helpText();
  const ServerConfig defaults;
  EXPECT_THAT(help, HasSubstr("Usage: semmapd"));
  for (const char* option :
       {"--config FILE", "--grpc HOST:PORT", "--db FILE", "--log-level LEVEL", "--print-config", "--version",
        "-h, --help"}) {
    EXPECT_THAT(help, HasSubstr(option));
  }
  for (const ParamInfo& p : listParameters(defaults)) {
    EXPECT_THAT(help, HasSubstr("--" + p.name + "=" + p.type + " ")) << p.name;
    EXPECT_THAT(help, HasSubstr(p.description)) << p.name;
  }
  EXPECT_THAT(help, HasSubstr("--mapper.preprocess.voxel_leaf_m=NUM  (default 0.02)  voxel grid leaf size, m"));
  EXPECT_THAT(help, HasSubstr("[mapper.preprocess.outliers]"));
  EXPECT_THAT(help, HasSubstr("--mapper.existence.per_class.<CLASS>.window_size=INT"));
  EXPECT_THAT(help, HasSubstr("--mapper.existence.per_class.<CLASS>.delete_below=NUM "));
  EXPECT_THAT(help, HasSubstr("(default: as mapper.existence)"));
  for (const char* key : {"[labels]", "association_groups", "synonyms", "support_classes"}) {
    EXPECT_THAT(help, HasSubstr(key));
  }
  EXPECT_THAT(help, Not(HasSubstr("\"<CLASS>\""))) << "the placeholder is shown as typed";
}

}  // namespace
}  // namespace semmap::server

// ---------------------------------------------------------------------------
// Access control

namespace semmap::server {
namespace {

const std::string kTokens = R"(
[auth.tokens]
dashboard = { token = "read-only-0123456789", roles = ["read"] }
robot-1 = { token = "robot-one-0123456789", roles = ["ingest", "read"] }
ops = { token = "operator-0123456789a", roles = ["admin"] }
)";

TEST(ConfigAuth, TokensComeFromTheFileWithTheirRoles) {
  const TempFile file(kTokens);
  const auto r = parse({"--config", file.path(), "--grpc", "0.0.0.0:50051"});
  ASSERT_TRUE(r.ok()) << r.status() << ": with tokens, any address may be served";
  std::map<std::string, AuthToken> tokens;
  for (const AuthToken& t : r->config.auth.tokens) tokens[t.name] = t;
  ASSERT_EQ(tokens.size(), 3u);
  EXPECT_EQ(tokens["dashboard"].roles, std::vector<Role>{Role::kRead});
  EXPECT_EQ(tokens["robot-1"].roles, (std::vector<Role>{Role::kIngest, Role::kRead}));
  EXPECT_EQ(tokens["ops"].token, "operator-0123456789a");
  // Secrets are never printed.
  const std::string printed = toToml(r->config);
  EXPECT_THAT(printed, Not(HasSubstr("0123456789")));
  EXPECT_THAT(printed, HasSubstr("3 in the config file (secrets are not printed)"));
}

TEST(ConfigAuth, BadTokensAreRefusedNamingTheEntry) {
  EXPECT_THAT(applyError("[auth.tokens]\nx = \"just-a-string-0123456789\"\n"),
              HasSubstr("auth.tokens.x: expected { token = \"...\", roles = [...] }"));
  EXPECT_THAT(applyError("[auth.tokens]\nx = { token = \"t-0123456789abcdef\", roles = [\"root\"] }\n"),
              HasSubstr("auth.tokens.x.roles: string \"root\" is not a role (read, ingest or admin)"));
  EXPECT_THAT(applyError("[auth.tokens]\nx = { token = \"t-0123456789abcdef\", roles = [], extra = 1 }\n"),
              HasSubstr("auth.tokens.x"));
  const TempFile short_token("[auth.tokens]\nx = { token = \"short\", roles = [\"read\"] }\n");
  EXPECT_THAT(parseError({"--config", short_token.path()}), HasSubstr("auth.tokens.x: the token has 5 characters"));
  const TempFile no_roles("[auth.tokens]\nx = { token = \"t-0123456789abcdef\", roles = [] }\n");
  EXPECT_THAT(parseError({"--config", no_roles.path()}), HasSubstr("auth.tokens.x.roles: give at least one"));
  const TempFile twice(
      "[auth.tokens]\na = { token = \"same-0123456789abcd\", roles = [\"read\"] }\n"
      "b = { token = \"same-0123456789abcd\", roles = [\"admin\"] }\n");
  EXPECT_THAT(parseError({"--config", twice.path()}), HasSubstr("the same token is given twice"));
  EXPECT_THAT(parseError({"--auth.tokens.x=abc"}), HasSubstr("tokens are set in the config file only"));
}

TEST(ConfigAuth, WithoutTokensOnlyLoopbackIsServedUnlessAllowed) {
  for (const char* address : {"127.0.0.1:50051", "localhost:50051", "[::1]:50051", "127.0.0.2:1"}) {
    EXPECT_TRUE(parse({"--grpc", address}).ok()) << address;
  }
  EXPECT_THAT(parseError({"--grpc", "0.0.0.0:50051"}),
              HasSubstr("server.grpc_address: 0.0.0.0:50051 is reachable from other machines, and no [auth.tokens]"));
  EXPECT_THAT(parseError({"--http", "[::]:8080"}), HasSubstr("server.http_address: [::]:8080"));
  // Loopback is what the host resolves to, not how its text starts.
  EXPECT_THAT(parseError({"--grpc", "127.attacker.invalid:50051"}),
              HasSubstr("127.attacker.invalid:50051 is reachable from other machines"));
  EXPECT_FALSE(parse({"--grpc", "0.0.0.0:50051", "--http", "off"}).ok());
  EXPECT_TRUE(parse({"--grpc", "127.0.0.1:50051", "--http", "off"}).ok());
  EXPECT_TRUE(parse({"--grpc", "0.0.0.0:50051", "--http", "0.0.0.0:8080", "--auth.allow_insecure_remote=true"}).ok());
}

// The files themselves are read (and the key checked against the
// certificate) when semmapd starts: tests/integration/test_tls.cpp.
TEST(ConfigTls, CertificateAndKeyComeTogether) {
  EXPECT_TRUE(parse({}).ok());
  EXPECT_FALSE(parse({}).value().config.tls.enabled());
  const auto both = parse({"--tls.cert_file=/etc/semmap/cert.pem", "--tls.key_file=/etc/semmap/key.pem"});
  ASSERT_TRUE(both.ok()) << both.status().message();
  EXPECT_TRUE(both->config.tls.enabled());
  EXPECT_THAT(parseError({"--tls.cert_file=/etc/semmap/cert.pem"}),
              HasSubstr("tls.key_file is empty: give both tls.cert_file and tls.key_file, or neither"));
  EXPECT_THAT(parseError({"--tls.key_file=/etc/semmap/key.pem"}), HasSubstr("tls.cert_file is empty"));
  EXPECT_THAT(parseError({"--tls.client_ca_file=/etc/semmap/ca.pem"}),
              HasSubstr("tls.client_ca_file needs tls.cert_file and tls.key_file"));
}

// Client certificates identify clients, so a server that requires them may
// listen on any address without tokens.
TEST(ConfigTls, MutualTlsAllowsRemoteAddressesWithoutTokens) {
  EXPECT_FALSE(parse({"--grpc", "0.0.0.0:50051", "--http", "off", "--tls.cert_file=c.pem", "--tls.key_file=k.pem"}).ok());
  EXPECT_TRUE(parse({"--grpc", "0.0.0.0:50051", "--http", "0.0.0.0:8080", "--tls.cert_file=c.pem",
                     "--tls.key_file=k.pem", "--tls.client_ca_file=ca.pem"})
                  .ok());
}

}  // namespace
}  // namespace semmap::server
