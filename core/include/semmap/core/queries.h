// Spatial and semantic queries over an ObjectMap. Pure functions over a
// const map: safe to run concurrently with each other, not with a writer.
// Every result is in a deterministic order (documented per function).
// Distances are between 2D footprints (0 when they touch or overlap).
#pragma once

#include <cstddef>
#include <optional>
#include <string>
#include <variant>
#include <vector>

#include "semmap/core/label_policy.h"
#include "semmap/core/object_map.h"
#include "semmap/core/status.h"

namespace semmap {

struct CircleRegion {
  Point2 center;
  double radius_m = 0.0;
};
using Region = std::variant<Box2, Polygon2, CircleRegion>;
// How an object's footprint must lie in a region for the object to be in it
// (a footprint of fewer than 3 vertices, without area, by its centroid always).
enum class RegionTest {
  kCentroid,    // its area centroid is in the region
  kIntersects,  // it touches or overlaps the region
  kWithin,      // all of it is in the region (its boundary may touch the region's)
};

struct ObjectFilter {
  std::vector<std::string> labels;  // query terms (synonyms apply); empty = any label
  std::vector<ObjectId> ids;        // empty = any id
  std::string seen_by;              // a robot id: only objects it observed; empty = any
  double min_likelihood = 0.0;
  // Tentative objects (not yet confirmed by the existence filter, most of
  // them ghosts of a wrong box) are left out unless asked for.
  bool include_tentative = false;
  std::optional<Region> region;
  RegionTest region_test = RegionTest::kCentroid;
  std::size_t limit = 0;  // 0 = no limit

  Status validate() const;
  bool matches(const MapObject& o, const LabelPolicy& labels) const;  // ignores limit
};

// A filter prepared for testing many objects: its label terms resolved
// (synonyms) once, its ids sorted. Same answers as ObjectFilter::matches.
class PreparedFilter {
 public:
  PreparedFilter(ObjectFilter filter, const LabelPolicy& policy);
  bool matches(const MapObject& o) const;  // ignores limit
  // False when no object with a label of this fingerprint can match.
  bool mayMatchLabel(std::uint32_t label_fingerprint) const;
  const ObjectFilter& filter() const { return filter_; }
  const std::vector<ObjectId>& ids() const { return ids_; }  // ascending, unique

 private:
  ObjectFilter filter_;
  std::vector<ObjectId> ids_;
  std::vector<LabelQuery> terms_;
};

// Objects passing the filter, ascending by id.
StatusOr<std::vector<ObjectId>> findObjects(const ObjectMap& map, const LabelPolicy& labels,
                                            const ObjectFilter& filter);

struct Neighbour {
  ObjectId id;
  double distance_m = 0.0;
};
// The k objects passing the filter nearest to `point` (footprint distance),
// ascending by distance, ties by id. filter.limit is ignored.
StatusOr<std::vector<Neighbour>> nearestObjects(const ObjectMap& map, const LabelPolicy& labels, const Point2& point,
                                                std::size_t k, const ObjectFilter& filter);

struct ObjectPair {
  ObjectId a, b;
  double distance_m = 0.0;
};
// "A near B within r": every pair (a, b), a != b, a passing `a_filter`, b
// passing `b_filter`, with footprint distance <= radius_m; ascending by
// distance, then a, then b. a_filter.limit caps the number of pairs.
StatusOr<std::vector<ObjectPair>> nearPairs(const ObjectMap& map, const LabelPolicy& labels,
                                            const ObjectFilter& a_filter, const ObjectFilter& b_filter,
                                            double radius_m);

struct OnConfig {
  static constexpr double kDefaultMinFootprintInside = 0.5;  // "mostly inside"
  static constexpr double kDefaultMaxGapM = 0.10;            // A's bottom within 10 cm of B's top
  double min_footprint_inside = kDefaultMinFootprintInside;
  double max_gap_m = kDefaultMaxGapM;
  Status validate() const;
};
// "A on B": A's footprint is at least min_footprint_inside inside B's and
// |A.z_min - B.z_max| <= max_gap_m. Pairs ascending by a, then b
// (distance_m = that vertical gap). a_filter.limit caps the number of pairs.
StatusOr<std::vector<ObjectPair>> onPairs(const ObjectMap& map, const LabelPolicy& labels, const ObjectFilter& a_filter,
                                          const ObjectFilter& support_filter, const OnConfig& config = {});

// The two relations for one pair, as nearPairs and onPairs test them (a != b
// is the caller's): the footprint distance if it is <= radius_m, and the
// vertical gap if a is on b.
std::optional<double> nearDistance(const MapObject& a, const MapObject& b, double radius_m);
std::optional<double> onGap(const MapObject& a, const MapObject& b, const OnConfig& config);

// The xy box around a non-empty footprint, grown by margin_m on every side:
// where the R-tree finds every object within margin_m of it.
Box2 grownBounds(const Polygon2& footprint, double margin_m);

}  // namespace semmap
