// semmapctl: command-line tool for semmap.
//   semmapctl replay DIR --offline --save MAP.geojson [--detections FILE] [--timings] [--config F] [--mapper.X=V]
//   semmapctl eval --gt GROUND_TRUTH.json --map MAP.geojson [--json] [--min-likelihood L]
//   semmapctl noise --in DETECTIONS.jsonl --out NOISY.jsonl [noise options]
#include <algorithm>
#include <cstdio>
#include <iostream>
#include <map>
#include <set>
#include <string>
#include <vector>

#include "cli_args.h"
#include "config.h"
#include "eval.h"
#include "semmap/storage/geojson.h"
#include "noise.h"
#include "remote_commands.h"
#include "replay.h"

namespace {

using namespace semmap;
using tools::fail;
using tools::parseArgs;
using tools::parseNumber;

constexpr const char* kUsage = R"(usage (offline: no server needed):
  semmapctl replay DIR --offline --save MAP.geojson [--detections FILE] [--timings] [--max-frames N] [--quiet]
                   [--include-tentative] [--config SEMMAPD.toml] [--mapper.NAME=VALUE]...
      Runs the mapping engine in-process over a dataset folder (layout of
      shared/data/redkitchen) and saves the final map's confirmed objects
      (all with --include-tentative) as GeoJSON. The engine takes semmapd's
      config file and --mapper.* flags (semmapd --help lists them).
  semmapctl eval --gt GROUND_TRUTH.json --map MAP.geojson [--json] [--min-likelihood L] [--include-tentative]
      Scores a map's confirmed objects against ground-truth footprints (TP/FP,
      IoU, Hausdorff, CoM; means over all matched same-label pairs, and over
      the TPs). --min-likelihood scores only objects with likelihood >= L
      (default 0: all); --include-tentative scores tentative objects too.
  semmapctl noise --in DETECTIONS.jsonl --out NOISY.jsonl [--profile default|heavy] [--drop P]
                  [--jitter PX] [--confuse P] [--hallucinate RATE] [--burst P] [--seed N]
                  [--width W] [--height H]
      Writes a noisy detector's boxes made from clean ones, for
      `replay --detections NOISY.jsonl`. Profile "default": drop 0.2, jitter
      8 px, confuse 0.1 (similar-looking classes), 0.1 hallucinations per
      frame. "heavy": drop 0.4, jitter 15 px, confuse 0.1 (Mug/Coffee cup,
      Table/Desk, Chair/Stool, Television/Computer monitor), 1 hallucination
      per frame (log-uniform 24-320 px, scored like true boxes), each object
      missed for 20 frames in a row from a start probability (--burst) of
      1/150 a frame. The options override the profile's values; seed 1, 640x480.
)";

// The engine's parameters from semmapd's --config FILE and --mapper.NAME
// flags among `argv` (taken out of it), parsed as semmapd parses them, so
// that an offline replay maps exactly as a server with that file would.
StatusOr<MapperConfig> takeEngineConfig(std::vector<char*>& argv) {
  std::vector<const char*> engine = {"semmapctl replay"};
  std::vector<char*> rest;
  for (std::size_t i = 0; i < argv.size(); ++i) {
    const std::string arg = argv[i];
    const bool engine_flag = arg == "--config" || arg.starts_with("--config=") || arg.starts_with("--mapper.");
    if (i < 2 || !engine_flag) {
      rest.push_back(argv[i]);
      continue;
    }
    engine.push_back(argv[i]);
    if (arg.find('=') == std::string::npos && i + 1 < argv.size()) engine.push_back(argv[++i]);
  }
  argv = std::move(rest);
  auto parsed = server::parseCommandLine(static_cast<int>(engine.size()), engine.data());
  if (!parsed.ok()) return parsed.status();
  return parsed->config.mapper;
}

int runReplay(int raw_argc, char** raw_argv) {
  std::vector<char*> remaining(raw_argv, raw_argv + raw_argc);
  auto engine = takeEngineConfig(remaining);
  if (!engine.ok()) return fail(engine.status());
  const int argc = static_cast<int>(remaining.size());
  char** argv = remaining.data();
  auto args = parseArgs(argc, argv, 2, {"--save", "--detections", "--max-frames"},
                        {"--offline", "--timings", "--quiet", "--include-tentative"});
  if (!args.ok()) return fail(args.status());
  if (args->positional.size() != 1) return fail(Status::InvalidArgument("replay needs exactly one dataset folder"));
  if (!args->options.count("--save")) return fail(Status::InvalidArgument("replay --offline needs --save MAP.geojson"));
  std::size_t max_frames = 0;
  if (args->options.count("--max-frames")) {
    try {
      max_frames = std::stoul(args->options["--max-frames"]);
    } catch (const std::exception&) {
      return fail(Status::InvalidArgument("--max-frames needs a non-negative integer"));
    }
  }
  auto dataset = tools::loadDataset(args->positional[0], args->options["--detections"]);
  if (!dataset.ok()) return fail(dataset.status());
  auto mapper = Mapper::create(*engine);
  if (!mapper.ok()) return fail(mapper.status());

  const bool quiet = args->flags.count("--quiet") > 0;
  tools::ReplayOptions options;
  options.max_frames = max_frames;
  options.progress = [&](std::size_t done, std::size_t total) {
    if (quiet) return;
    if (done % 25 == 0 || done == total) {
      std::fprintf(stderr, "\rreplay: frame %zu / %zu, %zu objects", done, total, mapper->objects().size());
      if (done == total) std::fprintf(stderr, "\n");
    }
  };
  auto summary = tools::replayDataset(*dataset, *mapper, options);
  if (!summary.ok()) return fail(summary.status());
  if (summary->rejected) {
    std::fprintf(stderr, "replay: %zu frames rejected, first: %s\n", summary->rejected, summary->first_error.c_str());
  }
  const bool tentative = args->flags.count("--include-tentative") > 0;
  const nlohmann::json geojson = storage::mapToGeoJson(mapper->objects(), tentative);
  Status saved = storage::writeJsonFile(args->options["--save"], geojson);
  if (!saved.ok()) return fail(saved);
  std::printf("saved %zu %sobjects to %s (%zu in the map)\n", geojson["features"].size(),
              tentative ? "" : "confirmed ", args->options["--save"].c_str(), mapper->objects().size());
  if (args->flags.count("--timings")) std::printf("\n%s", tools::timingTable(*summary).c_str());
  return summary->rejected == summary->frames && summary->frames > 0 ? 1 : 0;
}

int runEval(int argc, char** argv) {
  auto args = parseArgs(argc, argv, 2, {"--gt", "--map", "--min-likelihood"}, {"--json", "--include-tentative"});
  if (!args.ok()) return fail(args.status());
  if (!args->positional.empty()) return fail(Status::InvalidArgument("unexpected argument " + args->positional[0]));
  if (!args->options.count("--gt") || !args->options.count("--map")) {
    return fail(Status::InvalidArgument("eval needs --gt GROUND_TRUTH.json and --map MAP.geojson"));
  }
  auto gt = tools::readGroundTruth(args->options["--gt"]);
  if (!gt.ok()) return fail(gt.status());
  auto map = storage::readMapGeoJson(args->options["--map"]);
  if (!map.ok()) return fail(map.status());
  if (args->options.count("--min-likelihood")) {
    auto min = parseNumber(args->options["--min-likelihood"], "--min-likelihood");
    if (!min.ok()) return fail(min.status());
    std::erase_if(*map, [&](const storage::MapFeature& f) { return f.likelihood < *min; });
  }
  if (!args->flags.count("--include-tentative")) {  // what a server serves: confirmed objects
    std::erase_if(*map, [](const storage::MapFeature& f) { return !f.confirmed; });
  }
  const tools::EvalResult result = tools::evaluate(*gt, *map, LabelPolicy::defaults());
  if (args->flags.count("--json")) {
    std::printf("%s\n", tools::evalToJson(result).dump().c_str());
  } else {
    std::printf("%s", tools::evalToTable(result).c_str());
  }
  return 0;
}

int runNoise(int argc, char** argv) {
  auto args = parseArgs(
      argc, argv, 2,
      {"--in", "--out", "--profile", "--drop", "--jitter", "--confuse", "--hallucinate", "--burst", "--seed", "--width",
       "--height"},
      {});
  if (!args.ok()) return fail(args.status());
  if (!args->options.count("--in") || !args->options.count("--out")) {
    return fail(Status::InvalidArgument("noise needs --in DETECTIONS.jsonl and --out NOISY.jsonl"));
  }
  auto profile = tools::DetectorNoise::profile(args->get("--profile", "default"));
  if (!profile.ok()) return fail(profile.status());
  tools::DetectorNoise noise = *profile;
  PinholeIntrinsics image;
  image.width = 640;
  image.height = 480;
  const std::pair<const char*, double*> numbers[] = {{"--drop", &noise.drop_probability},
                                                     {"--jitter", &noise.jitter_px},
                                                     {"--confuse", &noise.confuse_probability},
                                                     {"--hallucinate", &noise.hallucinations_per_frame},
                                                     {"--burst", &noise.burst_start_probability}};
  for (const auto& [name, field] : numbers) {
    if (!args->options.count(name)) continue;
    auto v = parseNumber(args->options[name], name);
    if (!v.ok()) return fail(v.status());
    *field = *v;
  }
  const std::pair<const char*, int*> sizes[] = {{"--width", &image.width}, {"--height", &image.height}};
  for (const auto& [name, field] : sizes) {
    if (!args->options.count(name)) continue;
    auto v = parseNumber(args->options[name], name);
    if (!v.ok() || *v < 1) return fail(Status::InvalidArgument(std::string(name) + " needs a positive integer"));
    *field = static_cast<int>(*v);
  }
  if (args->options.count("--seed")) {
    auto v = parseNumber(args->options["--seed"], "--seed");
    if (!v.ok() || *v < 0) return fail(Status::InvalidArgument("--seed needs a non-negative integer"));
    noise.seed = static_cast<std::uint64_t>(*v);
  }
  if (Status s = noise.validate(); !s.ok()) return fail(s);
  auto clean = tools::readDetections(args->options["--in"]);
  if (!clean.ok()) return fail(clean.status());
  if (Status s = tools::writeDetections(args->options["--out"], tools::addDetectorNoise(*clean, image, noise));
      !s.ok()) {
    return fail(s);
  }
  std::printf("wrote noisy detections for %zu frames to %s\n", clean->size(), args->options["--out"].c_str());
  return 0;
}

}  // namespace

int main(int raw_argc, char** raw_argv) {
  // Global options may come before the command: `semmapctl --server H:P objects`.
  std::vector<char*> globals, rest = {raw_argv[0]};
  int i = 1;
  for (; i + 1 < raw_argc; i += 2) {
    const std::string arg = raw_argv[i];
    if (arg != "--server" && arg != "--map" && arg != "--token" && !arg.starts_with("--tls-")) break;
    globals.push_back(raw_argv[i]);
    globals.push_back(raw_argv[i + 1]);
  }
  rest.insert(rest.end(), raw_argv + i, raw_argv + raw_argc);
  rest.insert(rest.end(), globals.begin(), globals.end());
  const int argc = static_cast<int>(rest.size());
  char** argv = rest.data();
  if (argc < 2 || std::string(argv[1]) == "--help" || std::string(argv[1]) == "-h") {
    std::fputs(kUsage, argc < 2 ? stderr : stdout);
    std::fputs(tools::kRemoteUsage, argc < 2 ? stderr : stdout);
    return argc < 2 ? 2 : 0;
  }
  const std::string command = argv[1];
  if (command == "replay") {
    const bool offline = std::any_of(argv + 2, argv + argc, [](const char* a) { return std::string(a) == "--offline"; });
    return offline ? runReplay(argc, argv) : tools::runRemoteCommand(argc, argv);
  }
  if (tools::isRemoteCommand(command)) return tools::runRemoteCommand(argc, argv);
  if (command == "eval") return runEval(argc, argv);
  if (command == "noise") return runNoise(argc, argv);
  std::fprintf(stderr, "semmapctl: unknown command '%s'\n%s", command.c_str(), kUsage);
  return 2;
}
