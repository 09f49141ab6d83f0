// The objects of one map and the R*-tree (Boost.Geometry) over their
// footprint envelopes. Ids are assigned here and never reused.
//
// Ownership: every object is held as an immutable, shared piece
// (std::shared_ptr<const MapObject>). Copying an ObjectMap copies pointers
// and the index, never points: that is what makes the server's per-batch
// read snapshot cheap. A change replaces the object with a new piece, so a
// copy taken earlier keeps seeing the old one.
//
// Threading: not thread-safe. One writer (the Mapper) at a time; readers must
// not run concurrently with a writer of the same ObjectMap. Copies are
// independent: a reader may use a copy while the writer changes the
// original (the shared pieces are never modified).
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <iterator>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "semmap/core/evidence.h"
#include "semmap/core/likelihood.h"
#include "semmap/core/shapes.h"
#include "semmap/core/types.h"

namespace semmap {

// One robot's observations of an object.
struct Sighting {
  double first_seen_s = 0.0;  // frame timestamps
  double last_seen_s = 0.0;
  std::uint64_t observations = 0;
  friend bool operator==(const Sighting&, const Sighting&) = default;
};

struct MapObject {
  ObjectId id;
  std::string label;                           // the label with the highest accumulated score
  std::map<std::string, double> label_scores;  // accumulated detection scores per label
  // Map frame, one point per voxel, each with its observation and
  // contradiction counts; shapes use the points with enough support.
  EvidenceCloud cloud;
  ObjectShapes shapes;
  ExistenceHistory existence;
  double likelihood = 0.0;               // the paper's, of `existence`, with the class's scale
  ExistenceBelief belief;                // decides confirmation and deletion
  // Associable objects that another box observed in the same frame as this
  // one: two objects for sure, never joined as pieces of one (an observation
  // that covers both still merges them: association decides by overlap).
  // Ascending; ids of objects deleted since may remain.
  std::vector<ObjectId> seen_apart;
  int merges_since_refinement = 0;       // refinement re-clusters after K merges
  std::uint64_t version = 0;             // bumped on every change: the object's own counter
  // The map version of the object's last change (created or updated): where
  // a change stream resumes to see what changes it next. 0: unknown (it
  // changed before a store migrated to schema 7 and its history was trimmed).
  std::uint64_t last_changed_map_version = 0;
  std::uint64_t total_observations = 0;  // hits over the object's life
  double first_seen_s = 0.0;
  double last_seen_s = 0.0;
  std::map<std::string, Sighting> seen_by;  // robot id -> its observations
};

// Axis-aligned xy box, metres.
struct Box2 {
  Point2 min;
  Point2 max;
};

class ObjectMap {
  // The id next to its piece, so that a lookup's binary search reads one
  // contiguous array instead of following a pointer per step; and its
  // label's fingerprint, so that a scan for a class passes over the other
  // classes without reading their objects.
  struct Slot {
    ObjectId id;
    std::uint32_t label_fingerprint = 0;  // labelFingerprint(object->label)
    std::shared_ptr<const MapObject> object;
  };
  using Pieces = std::vector<Slot>;  // ascending id

 public:
  // What iterating the map yields: (id, object), like a std::map's entries.
  using Entry = std::pair<const ObjectId, const MapObject&>;
  class Iterator {
   public:
    using iterator_category = std::forward_iterator_tag;
    using value_type = Entry;
    using difference_type = std::ptrdiff_t;
    using reference = Entry;
    struct pointer {
      Entry entry;
      const Entry* operator->() const { return &entry; }
    };
    Iterator() = default;
    Entry operator*() const { return {it_->id, *it_->object}; }
    pointer operator->() const { return {**this}; }
    Iterator& operator++() {
      ++it_;
      return *this;
    }
    Iterator operator++(int) {
      Iterator old = *this;
      ++it_;
      return old;
    }
    friend bool operator==(const Iterator&, const Iterator&) = default;

   private:
    friend class ObjectMap;
    explicit Iterator(Pieces::const_iterator it) : it_(it) {}
    Pieces::const_iterator it_;
  };
  // The objects in ascending id order; valid until the map changes.
  class View {
   public:
    Iterator begin() const { return Iterator(pieces_->begin()); }
    Iterator end() const { return Iterator(pieces_->end()); }
    std::size_t size() const { return pieces_->size(); }
    bool empty() const { return pieces_->empty(); }

   private:
    friend class ObjectMap;
    explicit View(const Pieces& pieces) : pieces_(&pieces) {}
    const Pieces* pieces_;
  };

  ObjectMap();
  ~ObjectMap();
  ObjectMap(ObjectMap&&) noexcept;
  ObjectMap& operator=(ObjectMap&&) noexcept;
  // Copies the object pointers and the index (O(n) pointers, no clouds).
  ObjectMap(const ObjectMap&);
  ObjectMap& operator=(const ObjectMap&);

  // Assigns the next id (ignoring object.id) and indexes the object.
  ObjectId insert(MapObject object);
  // Reloading a stored map: keeps object.id, which must be unused and below
  // nextId(). Returns false otherwise.
  bool restore(MapObject object);
  // Reloading a whole stored map at once: the objects, as the immutable
  // pieces the map holds (ids ascending, none 0, all below next_id), with
  // the index bulk-loaded (packed) in one pass,
  // a fraction of the cost of one R*-tree insertion per object; later
  // changes insert and remove with the R* rules as usual. Queries answer the
  // same (their results are sorted by id or distance). nullopt when the ids
  // or next_id break those rules.
  static std::optional<ObjectMap> restored(std::uint64_t next_id,
                                           std::vector<std::shared_ptr<const MapObject>> objects);
  // The id the next insert() assigns; ids are never reused, so a reloaded
  // map must continue from the stored value (>= every id in the map + 1).
  std::uint64_t nextId() const { return next_id_; }
  bool setNextId(std::uint64_t next_id);
  // Replaces the object with the same id and re-indexes it. Returns false if
  // there is no such object.
  bool replace(MapObject object);
  bool erase(ObjectId id);

  // Valid until that object is replaced or erased in this map.
  const MapObject* find(ObjectId id) const;
  std::size_t size() const { return objects_.size(); }
  bool empty() const { return objects_.empty(); }
  // All objects in ascending id order.
  View objects() const { return View(objects_); }
  // Calls visit(object) in ascending id order for the objects whose label
  // fingerprint label_may_match(fingerprint) accepts, until visit returns
  // false. The others are passed over on the map's own array, without
  // reading them (each a cache miss in a large map).
  template <typename LabelMayMatch, typename Visit>
  void visitObjects(LabelMayMatch&& label_may_match, Visit&& visit) const {
    for (const Slot& slot : objects_) {
      if (label_may_match(slot.label_fingerprint) && !visit(*slot.object)) return;
    }
  }

  // Ids (ascending) of objects whose footprint envelope intersects `box`;
  // with `label_may_match`, only of those whose label fingerprint it accepts
  // (tested inside the index search, on the index's entries).
  std::vector<ObjectId> envelopeIntersects(
      const Box2& box, const std::function<bool(std::uint32_t label_fingerprint)>& label_may_match = {}) const;
  // Ids (ascending) of objects with an empty footprint: they are not in the
  // index, so no envelope query finds them.
  const std::vector<ObjectId>& unindexed() const { return unindexed_; }
  // An indexed object as the index holds it.
  struct Indexed {
    ObjectId id;
    double envelope_distance_m = 0.0;
    std::uint32_t label_fingerprint = 0;  // labelFingerprint(label)
  };
  // Visits indexed objects in order of increasing envelope distance to `p`
  // (a lower bound of the footprint distance), ties by id; `visit` returns
  // false to stop. Touches only the part of the index up to the last
  // visited distance. With `label_may_match`, objects whose label
  // fingerprint it rejects are passed over inside the index search and
  // never visited: the search for the nearest of one class then ranks only
  // that class's objects. `expected_visits` (how many objects the visitor
  // will likely take) sizes the first index search; later ones double it.
  static constexpr std::size_t kDefaultExpectedVisits = 16;  // one R*-tree node's worth
  void visitByEnvelopeDistance(const Point2& p, const std::function<bool(const Indexed&)>& visit,
                               const std::function<bool(std::uint32_t label_fingerprint)>& label_may_match = {},
                               std::size_t expected_visits = kDefaultExpectedVisits) const;

 private:
  struct Index;
  // label_fingerprint: labelFingerprint(object.label), as its slot holds it.
  void indexInsert(const MapObject& object, std::uint32_t label_fingerprint);
  void indexRemove(const MapObject& object, std::uint32_t label_fingerprint);
  Pieces::iterator locate(ObjectId id);
  Pieces::const_iterator locate(ObjectId id) const;

  Pieces objects_;
  std::unique_ptr<Index> index_;
  std::vector<ObjectId> unindexed_;  // ascending
  std::uint64_t next_id_ = 1;
};

}  // namespace semmap
