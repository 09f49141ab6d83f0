#include "semmap/core/queries.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <iterator>
#include <limits>
#include <optional>

#include "semmap/core/geometry2d.h"

namespace semmap {

Box2 grownBounds(const Polygon2& footprint, double margin_m) {
  Box2 b{footprint.front(), footprint.front()};
  for (const Point2& p : footprint) {
    b.min = {std::min(b.min.x, p.x), std::min(b.min.y, p.y)};
    b.max = {std::max(b.max.x, p.x), std::max(b.max.y, p.y)};
  }
  b.min = {b.min.x - margin_m, b.min.y - margin_m};
  b.max = {b.max.x + margin_m, b.max.y + margin_m};
  return b;
}

namespace {

bool inRegion(const Point2& p, const Region& region) {
  if (const auto* box = std::get_if<Box2>(&region)) {
    return p.x >= box->min.x && p.x <= box->max.x && p.y >= box->min.y && p.y <= box->max.y;
  }
  if (const auto* polygon = std::get_if<Polygon2>(&region)) return polygonContains(*polygon, p);
  const auto& c = std::get<CircleRegion>(region);
  return std::hypot(p.x - c.center.x, p.y - c.center.y) <= c.radius_m;
}

Polygon2 boxPolygon(const Box2& b) { return {b.min, {b.max.x, b.min.y}, b.max, {b.min.x, b.max.y}}; }

// Whether a footprint (at least 3 vertices) touches or overlaps the region.
bool intersectsRegion(const Polygon2& footprint, const Region& region) {
  if (const auto* box = std::get_if<Box2>(&region)) return polygonsIntersect(footprint, boxPolygon(*box));
  if (const auto* polygon = std::get_if<Polygon2>(&region)) return polygonsIntersect(footprint, *polygon);
  const auto& c = std::get<CircleRegion>(region);
  return pointPolygonDistance(c.center, footprint) <= c.radius_m;
}

// Whether all of a footprint (at least 3 vertices) is in the region: a disc
// is convex, so it holds a polygon when it holds its vertices.
bool withinRegion(const Polygon2& footprint, const Region& region) {
  if (const auto* polygon = std::get_if<Polygon2>(&region)) return polygonCoveredBy(footprint, *polygon);
  return std::all_of(footprint.begin(), footprint.end(), [&](const Point2& p) { return inRegion(p, region); });
}

// A footprint of fewer than 3 vertices (an object of one or two voxels)
// is tested by its centroid whatever the test.
bool inRegion(const MapObject& o, const Region& region, RegionTest test) {
  const Polygon2& footprint = o.shapes.footprint;
  if (test == RegionTest::kCentroid || footprint.size() < 3) return inRegion(o.shapes.centroid_2d, region);
  return test == RegionTest::kIntersects ? intersectsRegion(footprint, region) : withinRegion(footprint, region);
}

// The axis-aligned box around a (valid) region.
Box2 boundsOf(const Region& region) {
  if (const auto* box = std::get_if<Box2>(&region)) return *box;
  if (const auto* polygon = std::get_if<Polygon2>(&region)) return grownBounds(*polygon, 0.0);
  const auto& c = std::get<CircleRegion>(region);
  return {{c.center.x - c.radius_m, c.center.y - c.radius_m}, {c.center.x + c.radius_m, c.center.y + c.radius_m}};
}

bool finitePoint(const Point2& p) { return std::isfinite(p.x) && std::isfinite(p.y); }

// Sorted union of two ascending id lists.
std::vector<ObjectId> unite(const std::vector<ObjectId>& a, const std::vector<ObjectId>& b) {
  std::vector<ObjectId> out;
  out.reserve(a.size() + b.size());
  std::set_union(a.begin(), a.end(), b.begin(), b.end(), std::back_inserter(out));
  return out;
}

}  // namespace

PreparedFilter::PreparedFilter(ObjectFilter filter, const LabelPolicy& policy)
    : filter_(std::move(filter)), ids_(filter_.ids) {
  std::sort(ids_.begin(), ids_.end());
  ids_.erase(std::unique(ids_.begin(), ids_.end()), ids_.end());
  for (const std::string& term : filter_.labels) terms_.push_back(policy.resolveQuery(term));
}

bool PreparedFilter::matches(const MapObject& o) const {
  if (!filter_.include_tentative && !o.belief.confirmed()) return false;
  if (o.likelihood < filter_.min_likelihood) return false;
  if (!ids_.empty() && !std::binary_search(ids_.begin(), ids_.end(), o.id)) return false;
  if (!filter_.seen_by.empty() && !o.seen_by.count(filter_.seen_by)) return false;
  if (!terms_.empty() &&
      std::none_of(terms_.begin(), terms_.end(), [&](const LabelQuery& q) { return q.matches(o.label); })) {
    return false;
  }
  return !filter_.region || inRegion(o, *filter_.region, filter_.region_test);
}

bool PreparedFilter::mayMatchLabel(std::uint32_t label_fingerprint) const {
  return terms_.empty() ||
         std::any_of(terms_.begin(), terms_.end(), [&](const LabelQuery& q) { return q.mayMatch(label_fingerprint); });
}

namespace {

// A prepared filter with the searches that narrow a map to its candidates.
class Matcher : public PreparedFilter {
 public:
  using PreparedFilter::PreparedFilter;

  // mayMatchLabel for the index's searches, which then pass over the other
  // classes' entries without looking their objects up; empty when the
  // filter takes every label.
  std::function<bool(std::uint32_t)> indexLabelFilter() const {
    if (filter().labels.empty()) return {};
    return [this](std::uint32_t label_fingerprint) { return mayMatchLabel(label_fingerprint); };
  }

  // Ascending ids of the objects the filter can match, narrowed with the
  // ids or the R-tree (an object in a region, by any test, has a footprint
  // envelope that meets the region's bounds); nullopt when every object has to be
  // tested. Candidates still need matches().
  std::optional<std::vector<ObjectId>> candidates(const ObjectMap& map) const {
    if (!ids().empty()) {
      std::vector<ObjectId> present;
      for (ObjectId id : ids()) {
        if (map.find(id)) present.push_back(id);
      }
      return present;
    }
    if (filter().region) {
      return unite(map.envelopeIntersects(boundsOf(*filter().region), indexLabelFilter()), map.unindexed());
    }
    return std::nullopt;
  }

  // Calls visit(object) for each object passing the filter, ascending by id,
  // until it returns false.
  template <typename Visit>
  void forEachMatch(const ObjectMap& map, Visit&& visit) const {
    if (const std::optional<std::vector<ObjectId>> ids = candidates(map)) {
      for (ObjectId id : *ids) {
        const MapObject& o = *map.find(id);
        if (matches(o) && !visit(o)) return;
      }
      return;
    }
    map.visitObjects([&](std::uint32_t label_fingerprint) { return mayMatchLabel(label_fingerprint); },
                     [&](const MapObject& o) { return !matches(o) || visit(o); });
  }
};

}  // namespace

Status ObjectFilter::validate() const {
  for (const std::string& l : labels) {
    if (LabelPolicy::normalize(l).empty()) return Status::InvalidArgument("filter: a label is empty");
  }
  if (!std::isfinite(min_likelihood) || min_likelihood < 0.0 || min_likelihood > 1.0) {
    return Status::InvalidArgument("filter: min_likelihood must be in [0, 1]");
  }
  if (region) {
    if (const auto* box = std::get_if<Box2>(&*region)) {
      if (!finitePoint(box->min) || !finitePoint(box->max) || box->min.x > box->max.x || box->min.y > box->max.y) {
        return Status::InvalidArgument("filter: region box needs finite min <= max");
      }
    } else if (const auto* polygon = std::get_if<Polygon2>(&*region)) {
      if (polygon->size() < 3) return Status::InvalidArgument("filter: region polygon needs at least 3 vertices");
      for (const Point2& p : *polygon) {
        if (!finitePoint(p)) return Status::InvalidArgument("filter: region polygon has a NaN or inf vertex");
      }
      if (polygonArea(*polygon) <= 0.0) return Status::InvalidArgument("filter: region polygon has no area");
      if (!polygonIsSimple(*polygon)) {
        return Status::InvalidArgument(
            "filter: region polygon is not simple (its edges cross or touch); give its outline once, in order");
      }
    } else {
      const auto& c = std::get<CircleRegion>(*region);
      if (!finitePoint(c.center) || !std::isfinite(c.radius_m) || c.radius_m < 0.0) {
        return Status::InvalidArgument("filter: region circle needs a finite centre and radius >= 0");
      }
    }
  }
  return Status::Ok();
}

bool ObjectFilter::matches(const MapObject& o, const LabelPolicy& policy) const {
  return Matcher(*this, policy).matches(o);
}

StatusOr<std::vector<ObjectId>> findObjects(const ObjectMap& map, const LabelPolicy& labels,
                                            const ObjectFilter& filter) {
  SEMMAP_RETURN_IF_ERROR(filter.validate());
  std::vector<ObjectId> out;
  Matcher(filter, labels).forEachMatch(map, [&](const MapObject& o) {
    out.push_back(o.id);
    return !filter.limit || out.size() < filter.limit;
  });
  return out;
}

StatusOr<std::vector<Neighbour>> nearestObjects(const ObjectMap& map, const LabelPolicy& labels, const Point2& point,
                                                std::size_t k, const ObjectFilter& filter) {
  SEMMAP_RETURN_IF_ERROR(filter.validate());
  if (!finitePoint(point)) return Status::InvalidArgument("nearest: the point must be finite");
  if (k == 0) return Status::InvalidArgument("nearest: k must be >= 1");
  const Matcher matcher(filter, labels);
  std::vector<Neighbour> best;  // sorted, at most k
  auto worse = [](const Neighbour& a, const Neighbour& b) {
    return a.distance_m != b.distance_m ? a.distance_m < b.distance_m : a.id < b.id;
  };
  auto consider = [&](const MapObject& o) {
    const Neighbour n{o.id, pointPolygonDistance(point, o.shapes.footprint)};
    best.insert(std::upper_bound(best.begin(), best.end(), n, worse), n);
    if (best.size() > k) best.pop_back();
  };
  if (!filter.ids.empty()) {
    // A handful of given objects: measure each rather than walk the index.
    // Objects without a footprint have no distance and are never neighbours.
    const std::vector<ObjectId> given = *matcher.candidates(map);
    for (ObjectId id : given) {
      const MapObject& o = *map.find(id);
      if (!o.shapes.footprint.empty() && matcher.matches(o)) consider(o);
    }
    return best;
  }
  map.visitByEnvelopeDistance(
      point,
      [&](const ObjectMap::Indexed& entry) {
        // Envelope distance bounds the footprint distance from below: once it
        // exceeds the k-th best, no later object can enter the result.
        if (best.size() == k && entry.envelope_distance_m > best.back().distance_m) return false;
        const MapObject& o = *map.find(entry.id);
        if (matcher.matches(o)) consider(o);
        return true;
      },
      // The k nearest by footprint are usually among the 2 k nearest by
      // envelope: the first index search asks for those (at 100,000
      // objects, 3 nearest of a class: about 30 % faster than asking for 16).
      matcher.indexLabelFilter(), 2 * k);
  return best;
}

StatusOr<std::vector<ObjectPair>> nearPairs(const ObjectMap& map, const LabelPolicy& labels,
                                            const ObjectFilter& a_filter, const ObjectFilter& b_filter,
                                            double radius_m) {
  SEMMAP_RETURN_IF_ERROR(a_filter.validate());
  SEMMAP_RETURN_IF_ERROR(b_filter.validate());
  if (!std::isfinite(radius_m) || radius_m < 0.0) return Status::InvalidArgument("near: radius must be >= 0");
  const Matcher a_matcher(a_filter, labels), b_matcher(b_filter, labels);
  // The footprint distance is symmetric: walk the side with fewer candidates
  // and find its partners through the R-tree.
  const std::optional<std::vector<ObjectId>> a_candidates = a_matcher.candidates(map);
  const std::optional<std::vector<ObjectId>> b_candidates = b_matcher.candidates(map);
  const bool from_a = a_candidates && (!b_candidates || a_candidates->size() < b_candidates->size());
  const Matcher& outer = from_a ? a_matcher : b_matcher;
  const Matcher& inner = from_a ? b_matcher : a_matcher;
  std::vector<ObjectPair> out;
  const std::function<bool(std::uint32_t)> inner_labels = inner.indexLabelFilter();
  outer.forEachMatch(map, [&](const MapObject& x) {
    if (x.shapes.footprint.empty()) return true;
    for (ObjectId yid : map.envelopeIntersects(grownBounds(x.shapes.footprint, radius_m), inner_labels)) {
      if (yid == x.id) continue;
      const MapObject& y = *map.find(yid);
      if (!inner.matches(y)) continue;
      const MapObject& a = from_a ? x : y;
      const MapObject& b = from_a ? y : x;
      if (const std::optional<double> d = nearDistance(a, b, radius_m)) out.push_back({a.id, b.id, *d});
    }
    return true;
  });
  std::sort(out.begin(), out.end(), [](const ObjectPair& x, const ObjectPair& y) {
    if (x.distance_m != y.distance_m) return x.distance_m < y.distance_m;
    if (x.a != y.a) return x.a < y.a;
    return x.b < y.b;
  });
  if (a_filter.limit && out.size() > a_filter.limit) out.resize(a_filter.limit);
  return out;
}

Status OnConfig::validate() const {
  if (!(min_footprint_inside > 0.0 && min_footprint_inside <= 1.0)) {
    return Status::InvalidArgument("on: min_footprint_inside must be in (0, 1]");
  }
  if (!(max_gap_m >= 0.0) || !std::isfinite(max_gap_m)) return Status::InvalidArgument("on: max_gap_m must be >= 0");
  return Status::Ok();
}

StatusOr<std::vector<ObjectPair>> onPairs(const ObjectMap& map, const LabelPolicy& labels, const ObjectFilter& a_filter,
                                          const ObjectFilter& support_filter, const OnConfig& config) {
  SEMMAP_RETURN_IF_ERROR(a_filter.validate());
  SEMMAP_RETURN_IF_ERROR(support_filter.validate());
  SEMMAP_RETURN_IF_ERROR(config.validate());
  const Matcher a_matcher(a_filter, labels), support_matcher(support_filter, labels);
  std::vector<ObjectPair> out;
  const std::function<bool(std::uint32_t)> support_labels = support_matcher.indexLabelFilter();
  a_matcher.forEachMatch(map, [&](const MapObject& a) {
    if (polygonArea(a.shapes.footprint) <= 0.0) return true;
    for (ObjectId bid : map.envelopeIntersects(grownBounds(a.shapes.footprint, 0.0), support_labels)) {
      if (bid == a.id) continue;
      const MapObject& b = *map.find(bid);
      if (!support_matcher.matches(b)) continue;
      const std::optional<double> gap = onGap(a, b, config);
      if (!gap) continue;
      out.push_back({a.id, bid, *gap});
      if (a_filter.limit && out.size() >= a_filter.limit) return false;
    }
    return true;
  });
  return out;
}

std::optional<double> nearDistance(const MapObject& a, const MapObject& b, double radius_m) {
  if (a.shapes.footprint.empty() || b.shapes.footprint.empty()) return std::nullopt;
  const double d = polygonDistance(a.shapes.footprint, b.shapes.footprint);
  return d <= radius_m ? std::optional<double>(d) : std::nullopt;
}

std::optional<double> onGap(const MapObject& a, const MapObject& b, const OnConfig& config) {
  const double a_area = polygonArea(a.shapes.footprint);
  if (a_area <= 0.0) return std::nullopt;
  const double gap = std::abs(a.shapes.z_min_m - b.shapes.z_max_m);
  if (gap > config.max_gap_m) return std::nullopt;
  if (intersectionArea(a.shapes.footprint, b.shapes.footprint) / a_area < config.min_footprint_inside) {
    return std::nullopt;
  }
  return gap;
}

}  // namespace semmap
