#include "synthetic_map.h"

#include <cmath>
#include <random>

#include "semmap/core/geometry2d.h"
#include "semmap/core/shapes.h"
#include "semmap/storage/map_store.h"

namespace semmap::bench {
namespace {

// One class of the redkitchen map: how often it occurs there and the median
// size of its objects (OBB length and width, z range, voxels at 2 cm).
struct ClassShape {
  const char* label;
  int count_in_redkitchen;
  double length_m, width_m, z_min_m, z_max_m;
  int points;
};

constexpr ClassShape kClasses[] = {
    {"Chair", 8, 0.50, 0.30, 0.05, 0.85, 900},
    {"Box", 3, 0.35, 0.28, 0.74, 0.84, 500},
    {"Mug", 2, 0.15, 0.13, 0.72, 0.82, 200},
    {"Book", 2, 0.45, 0.25, 0.66, 0.72, 230},
    {"Television", 2, 1.20, 0.25, 1.10, 1.80, 2500},
    {"Computer keyboard", 2, 0.40, 0.17, 0.85, 0.93, 280},
    {"Table", 1, 2.00, 1.00, 0.70, 0.75, 8000},
    {"Sink", 1, 0.60, 0.33, 0.73, 0.99, 1600},
    {"Remote control", 1, 0.18, 0.10, 0.75, 0.79, 140},
};

// Footprints are the hull of this many points in the object's rectangle:
// 10-20 vertices, like the real hulls (7-29).
constexpr int kFootprintSamples = 128;
// Each object's sides vary by this fraction either way around its class's median.
constexpr double kSizeSpread = 0.3;
// Point counts vary by this fraction either way around the class's median.
constexpr double kPointSpread = 0.5;
// Per voxel: observed 1 to this many times; contradicted once with this probability.
constexpr std::uint32_t kMaxVoxelObservations = 60;
constexpr double kContradictedShare = 0.1;
// A well-observed object: a full likelihood window, this share of it hits,
// seen by one robot over a minute.
constexpr double kHitShare = 0.9;
constexpr double kSightingSpanS = 60.0;

}  // namespace

double syntheticFloorSideM(const SyntheticMapOptions& options) {
  return std::sqrt(static_cast<double>(options.objects) / options.objects_per_m2);
}

ObjectMap buildSyntheticMap(const SyntheticMapOptions& options) {
  std::mt19937_64 rng(options.seed);
  std::vector<int> weights;
  for (const ClassShape& c : kClasses) weights.push_back(c.count_in_redkitchen);
  std::discrete_distribution<std::size_t> pick_class(weights.begin(), weights.end());
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  const double side = syntheticFloorSideM(options);

  ObjectMap map;
  for (std::size_t n = 0; n < options.objects; ++n) {
    const ClassShape& c = kClasses[pick_class(rng)];
    const double length = c.length_m * (1.0 - kSizeSpread + 2.0 * kSizeSpread * unit(rng));
    const double width = c.width_m * (1.0 - kSizeSpread + 2.0 * kSizeSpread * unit(rng));
    const double yaw = M_PI * unit(rng);
    const Point2 centre{options.origin_x + side * unit(rng), options.origin_y + side * unit(rng)};
    const double cos_yaw = std::cos(yaw), sin_yaw = std::sin(yaw);
    // A point of the object's rectangle in map coordinates.
    auto inRectangle = [&] {
      const double a = (unit(rng) - 0.5) * length, b = (unit(rng) - 0.5) * width;
      return Point2{centre.x + a * cos_yaw - b * sin_yaw, centre.y + a * sin_yaw + b * cos_yaw};
    };

    Cloud shape_points;
    for (int i = 0; i < kFootprintSamples; ++i) {
      const Point2 p = inRectangle();
      const double z = c.z_min_m + (c.z_max_m - c.z_min_m) * unit(rng);
      shape_points.emplace_back(static_cast<float>(p.x), static_cast<float>(p.y), static_cast<float>(z));
    }
    MapObject o;
    o.label = c.label;
    o.shapes = computeShapes(shape_points);
    if (options.with_clouds) {
      const auto points = static_cast<std::size_t>(c.points * (1.0 - kPointSpread + 2.0 * kPointSpread * unit(rng)));
      o.cloud.points.reserve(points);
      o.cloud.observations.reserve(points);
      o.cloud.contradictions.reserve(points);
      for (std::size_t i = 0; i < points; ++i) {
        const Point2 p = inRectangle();
        const double z = c.z_min_m + (c.z_max_m - c.z_min_m) * unit(rng);
        o.cloud.points.emplace_back(static_cast<float>(p.x), static_cast<float>(p.y), static_cast<float>(z));
        o.cloud.observations.push_back(1 + static_cast<std::uint32_t>(unit(rng) * (kMaxVoxelObservations - 1)));
        o.cloud.contradictions.push_back(unit(rng) < kContradictedShare ? 1 : 0);
      }
      o.shapes.point_count = points;
    }
    std::vector<bool> window;
    for (int i = 0; i < LikelihoodConfig::kDefaultWindowSize; ++i) window.push_back(unit(rng) < kHitShare);
    o.existence = ExistenceHistory(std::move(window));
    o.likelihood = o.existence.likelihood(LikelihoodConfig::kDefaultScale);
    o.total_observations = static_cast<std::uint64_t>(o.existence.observations());
    o.label_scores[c.label] =
        static_cast<double>(o.total_observations) * (0.5 + 0.5 * unit(rng));  // scores in [0.5, 1]
    o.version = o.total_observations;
    o.first_seen_s = 0.0;
    o.last_seen_s = kSightingSpanS * unit(rng);
    o.seen_by["robot-a"] = Sighting{o.first_seen_s, o.last_seen_s, o.total_observations};
    map.insert(std::move(o));
  }
  return map;
}

Status storeSyntheticMap(const ObjectMap& map, const std::string& db_path, const std::string& name) {
  // Large enough that transaction overhead does not count, small enough that
  // one commit's statement buffers stay modest.
  constexpr std::size_t kObjectsPerCommit = 5000;
  StatusOr<std::unique_ptr<storage::MapStore>> store = storage::MapStore::open(db_path);
  if (!store.ok()) return store.status();
  SEMMAP_RETURN_IF_ERROR((*store)->createMap(name, "# synthetic map written by semmap-bench", 0.0));
  storage::MapCommit commit;
  commit.counters.map_version = 1;
  commit.counters.next_object_id = map.nextId();
  for (const auto& [id, object] : map.objects()) {
    commit.upserts.push_back(&object);
    if (commit.upserts.size() == kObjectsPerCommit) {
      SEMMAP_RETURN_IF_ERROR((*store)->commit(name, commit));
      commit.upserts.clear();
    }
  }
  return (*store)->commit(name, commit);
}

const std::vector<std::string>& syntheticQueryTerms() {
  static const std::vector<std::string> terms = {"chair", "cup", "box", "book", "tv", "table", "keyboard"};
  return terms;
}

}  // namespace semmap::bench
