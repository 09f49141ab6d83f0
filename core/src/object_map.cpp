#include "semmap/core/object_map.h"

#include <algorithm>
#include <boost/geometry/index/rtree.hpp>
#include <boost/iterator/function_output_iterator.hpp>
#include <functional>
#include <limits>

#include "geometry_adapters.h"
#include "semmap/core/label_policy.h"

namespace semmap {
namespace {
namespace bgi = boost::geometry::index;
// An object as the index holds it: its box, and its label's fingerprint
// so that a search for a class passes over other classes without reading
// their objects (each one a cache miss in a large map).
struct IndexEntry {
  geo::Box box;
  ObjectId id;
  std::uint32_t label_fingerprint = 0;
};

static_assert(sizeof(IndexEntry) == 4 * sizeof(double) + sizeof(ObjectId) + 8,
              "tests/bench/reload_bench.cpp's memory estimate counts an index entry at this size");

struct EntryBox {
  using result_type = const geo::Box&;
  result_type operator()(const IndexEntry& e) const { return e.box; }
};

struct EntryEqual {
  bool operator()(const IndexEntry& a, const IndexEntry& b) const {
    return a.id == b.id && a.label_fingerprint == b.label_fingerprint && boost::geometry::equals(a.box, b.box);
  }
};

// The box an object is indexed under: its footprint's envelope, grown to
// hold the footprint's centroid too. The area centroid of a footprint lies
// inside its envelope already; holding it explicitly keeps region queries
// (which test the centroid) exact for any stored shapes, while every other
// use only needs a box that contains the footprint.
geo::Box indexBox(const ObjectShapes& shapes) {
  geo::Box b = geo::envelope(shapes.footprint);
  boost::geometry::expand(b, shapes.centroid_2d);
  return b;
}

IndexEntry entryOf(const MapObject& object, std::uint32_t label_fingerprint) {
  return {indexBox(object.shapes), object.id, label_fingerprint};
}

// tree.query(predicate, out), passing over the entries whose label
// fingerprint label_may_match rejects (inside the search) when it is given.
template <typename Tree, typename Predicate, typename Out>
void queryByLabel(const Tree& tree, const Predicate& predicate,
                  const std::function<bool(std::uint32_t)>& label_may_match, Out out) {
  if (label_may_match) {
    tree.query(predicate && bgi::satisfies([&](const IndexEntry& e) { return label_may_match(e.label_fingerprint); }),
               out);
  } else {
    tree.query(predicate, out);
  }
}

template <typename Slot>
bool byId(const Slot& slot, ObjectId id) {
  return slot.id < id;
}

}  // namespace

struct ObjectMap::Index {
  // R*-tree as in the paper; 16 entries per node is Boost's usual choice.
  bgi::rtree<IndexEntry, bgi::rstar<16>, EntryBox, EntryEqual> tree;
};

ObjectMap::ObjectMap() : index_(std::make_unique<Index>()) {}
ObjectMap::~ObjectMap() = default;
ObjectMap::ObjectMap(ObjectMap&&) noexcept = default;
ObjectMap& ObjectMap::operator=(ObjectMap&&) noexcept = default;
ObjectMap::ObjectMap(const ObjectMap& other)
    : objects_(other.objects_),
      index_(std::make_unique<Index>(*other.index_)),
      unindexed_(other.unindexed_),
      next_id_(other.next_id_) {}
ObjectMap& ObjectMap::operator=(const ObjectMap& other) {
  if (this != &other) *this = ObjectMap(other);
  return *this;
}

ObjectMap::Pieces::iterator ObjectMap::locate(ObjectId id) {
  return std::lower_bound(objects_.begin(), objects_.end(), id, byId<Slot>);
}

ObjectMap::Pieces::const_iterator ObjectMap::locate(ObjectId id) const {
  return std::lower_bound(objects_.begin(), objects_.end(), id, byId<Slot>);
}

void ObjectMap::indexInsert(const MapObject& object, std::uint32_t label_fingerprint) {
  if (object.shapes.footprint.empty()) {
    unindexed_.insert(std::lower_bound(unindexed_.begin(), unindexed_.end(), object.id), object.id);
    return;
  }
  index_->tree.insert(entryOf(object, label_fingerprint));
}

void ObjectMap::indexRemove(const MapObject& object, std::uint32_t label_fingerprint) {
  if (object.shapes.footprint.empty()) {
    auto it = std::lower_bound(unindexed_.begin(), unindexed_.end(), object.id);
    if (it != unindexed_.end() && *it == object.id) unindexed_.erase(it);
    return;
  }
  index_->tree.remove(entryOf(object, label_fingerprint));
}

bool ObjectMap::restore(MapObject object) {
  if (object.id.value == 0 || object.id.value >= next_id_) return false;
  const auto it = locate(object.id);
  if (it != objects_.end() && it->id == object.id) return false;
  const std::uint32_t fingerprint = labelFingerprint(object.label);
  indexInsert(object, fingerprint);
  const ObjectId id = object.id;
  objects_.insert(it, Slot{id, fingerprint, std::make_shared<const MapObject>(std::move(object))});
  return true;
}

std::optional<ObjectMap> ObjectMap::restored(std::uint64_t next_id,
                                             std::vector<std::shared_ptr<const MapObject>> objects) {
  ObjectMap map;
  if (!map.setNextId(next_id)) return std::nullopt;
  std::vector<IndexEntry> entries;
  entries.reserve(objects.size());
  map.objects_.reserve(objects.size());
  std::uint64_t previous = 0;
  for (std::shared_ptr<const MapObject>& o : objects) {
    if (!o || o->id.value <= previous || o->id.value >= next_id) return std::nullopt;
    previous = o->id.value;
    const std::uint32_t fingerprint = labelFingerprint(o->label);
    if (o->shapes.footprint.empty()) {
      map.unindexed_.push_back(o->id);  // ascending, as the ids
    } else {
      entries.push_back(entryOf(*o, fingerprint));
    }
    const ObjectId id = o->id;
    map.objects_.push_back(Slot{id, fingerprint, std::move(o)});
  }
  // The range constructor packs the tree (STR bulk loading).
  map.index_->tree = decltype(map.index_->tree)(entries.begin(), entries.end());
  return map;
}

bool ObjectMap::setNextId(std::uint64_t next_id) {
  if (next_id == 0 || (!objects_.empty() && next_id <= objects_.back().id.value)) return false;
  next_id_ = next_id;
  return true;
}

ObjectId ObjectMap::insert(MapObject object) {
  object.id = ObjectId{next_id_++};
  const ObjectId id = object.id;
  const std::uint32_t fingerprint = labelFingerprint(object.label);
  indexInsert(object, fingerprint);
  // Every id in the map is below next_id_: the new object goes last.
  objects_.push_back(Slot{id, fingerprint, std::make_shared<const MapObject>(std::move(object))});
  return id;
}

bool ObjectMap::replace(MapObject object) {
  const auto it = locate(object.id);
  if (it == objects_.end() || it->id != object.id) return false;
  const MapObject& old = *it->object;
  const std::uint32_t old_fingerprint = it->label_fingerprint;
  const std::uint32_t fingerprint = object.label == old.label ? old_fingerprint : labelFingerprint(object.label);
  // Most updates (a likelihood, a sighting) keep the shapes and the label:
  // the index entry stays as it is.
  const bool same_entry =
      old.shapes.footprint.empty() == object.shapes.footprint.empty() &&
      (object.shapes.footprint.empty() || EntryEqual()(entryOf(old, old_fingerprint), entryOf(object, fingerprint)));
  if (!same_entry) {
    indexRemove(old, old_fingerprint);
    indexInsert(object, fingerprint);
  }
  it->label_fingerprint = fingerprint;
  it->object = std::make_shared<const MapObject>(std::move(object));
  return true;
}

bool ObjectMap::erase(ObjectId id) {
  const auto it = locate(id);
  if (it == objects_.end() || it->id != id) return false;
  indexRemove(*it->object, it->label_fingerprint);
  objects_.erase(it);
  return true;
}

const MapObject* ObjectMap::find(ObjectId id) const {
  const auto it = locate(id);
  return it == objects_.end() || it->id != id ? nullptr : it->object.get();
}

std::vector<ObjectId> ObjectMap::envelopeIntersects(const Box2& box,
                                                    const std::function<bool(std::uint32_t)>& label_may_match) const {
  std::vector<ObjectId> ids;
  queryByLabel(index_->tree, bgi::intersects(geo::Box(box.min, box.max)), label_may_match,
               boost::make_function_output_iterator([&](const IndexEntry& e) { ids.push_back(e.id); }));
  std::sort(ids.begin(), ids.end());
  return ids;
}

void ObjectMap::visitByEnvelopeDistance(const Point2& p, const std::function<bool(const Indexed&)>& visit,
                                        const std::function<bool(std::uint32_t)>& label_may_match,
                                        std::size_t expected_visits) const {
  const auto& tree = index_->tree;
  const std::size_t n = tree.size();
  // Growing k-nearest queries: after a query for the k nearest, every entry
  // closer than the k-th is known, so the ring [done_below, k-th distance)
  // can be visited in order. Doubling k keeps the total work within twice
  // that of the last query, and a visitor that stops early (k nearest of a
  // class) never makes the index sort everything.
  double done_below = -std::numeric_limits<double>::infinity();  // entries closer than this were visited
  std::vector<Indexed> batch;
  auto nearer = [](const Indexed& a, const Indexed& b) {
    return a.envelope_distance_m != b.envelope_distance_m ? a.envelope_distance_m < b.envelope_distance_m : a.id < b.id;
  };
  auto collect = boost::make_function_output_iterator([&](const IndexEntry& e) {
    batch.push_back({e.id, boost::geometry::distance(p, e.box), e.label_fingerprint});
  });
  for (std::size_t k = std::max<std::size_t>(expected_visits, 1); n > 0; k *= 2) {
    batch.clear();
    queryByLabel(tree, bgi::nearest(p, static_cast<unsigned>(std::min(k, n))), label_may_match, collect);
    // Fewer than asked for: the search has run out of (matching) entries.
    const bool everything = batch.size() < k || k >= n;
    std::sort(batch.begin(), batch.end(), nearer);
    const double ring_end = everything ? std::numeric_limits<double>::infinity() : batch.back().envelope_distance_m;
    for (const Indexed& entry : batch) {
      if (entry.envelope_distance_m < done_below) continue;
      if (!everything && entry.envelope_distance_m >= ring_end) break;
      if (!visit(entry)) return;
    }
    if (everything) return;
    done_below = ring_end;
  }
}

}  // namespace semmap
