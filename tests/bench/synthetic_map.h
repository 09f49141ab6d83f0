// Synthetic maps of many objects for the query and reload benchmarks,
// shaped like the real redkitchen map: its class mix, footprint sizes,
// heights and point counts (measured on the map semmapctl replays from
// ../shared/data/redkitchen: 23 objects, 1 100 points each on average, hull
// footprints of 7-29 vertices, about 2 objects per square metre), repeated
// over a square floor large enough to keep that density.
//
// Deterministic for a given seed. Pure functions; thread-safe.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "semmap/core/object_map.h"
#include "semmap/core/status.h"

namespace semmap::bench {

struct SyntheticMapOptions {
  static constexpr double kDefaultObjectsPerM2 = 2.0;  // redkitchen: 23 objects on ~4 x 2.6 m
  static constexpr std::uint64_t kDefaultSeed = 1;

  std::size_t objects = 0;
  // With clouds: each object gets its class's number of points (+-50 %) with
  // per-voxel evidence counts, as a replayed map stores them. Without: empty
  // clouds (what queries read is the same).
  bool with_clouds = false;
  double objects_per_m2 = kDefaultObjectsPerM2;
  // The floor's lower corner: the objects lie in origin + [0, side]^2.
  double origin_x = 0.0, origin_y = 0.0;
  std::uint64_t seed = kDefaultSeed;
};

// The side of the square floor the objects are spread over.
double syntheticFloorSideM(const SyntheticMapOptions& options);

ObjectMap buildSyntheticMap(const SyntheticMapOptions& options);

// Writes `map` as map `name` into the SQLite map store at `db_path`
// (storage::MapStore: createMap, then transactions of a few thousand
// upserts), as semmapd would have stored it; no change log.
Status storeSyntheticMap(const ObjectMap& map, const std::string& db_path, const std::string& name);

// Query terms a planner would use for the synthetic classes ("cup" finds
// Mug through the default label policy's synonyms).
const std::vector<std::string>& syntheticQueryTerms();

}  // namespace semmap::bench
