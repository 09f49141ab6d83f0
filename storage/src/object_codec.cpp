#include "object_codec.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <type_traits>

namespace semmap::storage::codec {
namespace {

static_assert(std::endian::native == std::endian::little, "blobs are little-endian");

class Writer {
 public:
  template <typename T>
  void put(T value) {
    const auto* p = reinterpret_cast<const std::uint8_t*>(&value);
    bytes_.insert(bytes_.end(), p, p + sizeof(T));
  }
  void putString(const std::string& s) {
    put<std::uint32_t>(static_cast<std::uint32_t>(s.size()));
    bytes_.insert(bytes_.end(), s.begin(), s.end());
  }
  void putBytes(const Bytes& b) {
    put<std::uint32_t>(static_cast<std::uint32_t>(b.size()));
    bytes_.insert(bytes_.end(), b.begin(), b.end());
  }
  void putRaw(const void* data, std::size_t n) {
    const auto* p = static_cast<const std::uint8_t*>(data);
    bytes_.insert(bytes_.end(), p, p + n);
  }
  void reserve(std::size_t n) { bytes_.reserve(n); }
  Bytes take() { return std::move(bytes_); }

 private:
  Bytes bytes_;
};

class Reader {
 public:
  Reader(std::span<const std::uint8_t> bytes, const char* what) : bytes_(bytes), what_(what) {}

  template <typename T>
  bool get(T& value) {
    if (bytes_.size() - offset_ < sizeof(T)) return fail();
    std::memcpy(&value, bytes_.data() + offset_, sizeof(T));
    offset_ += sizeof(T);
    return true;
  }
  // A count of items of `item_size` bytes each that must fit in what is left.
  bool getCount(std::uint32_t& n, std::size_t item_size) {
    if (!get(n)) return false;
    if (item_size && n > (bytes_.size() - offset_) / item_size) return fail();
    return true;
  }
  bool getString(std::string& s) {
    std::uint32_t n = 0;
    if (!getCount(n, 1)) return false;
    s.assign(reinterpret_cast<const char*>(bytes_.data() + offset_), n);
    offset_ += n;
    return true;
  }
  // The next n bytes, for bulk decoding.
  bool take(std::size_t n, std::span<const std::uint8_t>& b) {
    if (bytes_.size() - offset_ < n) return fail();
    b = bytes_.subspan(offset_, n);
    offset_ += n;
    return true;
  }
  bool getBytes(std::span<const std::uint8_t>& b) {
    std::uint32_t n = 0;
    if (!getCount(n, 1)) return false;
    b = bytes_.subspan(offset_, n);
    offset_ += n;
    return true;
  }
  bool atEnd() const { return failed_ || offset_ == bytes_.size(); }
  Status finish() const {
    if (failed_) return Status::DataLoss(std::string("damaged ") + what_ + " blob (truncated or wrong length)");
    if (offset_ != bytes_.size()) return Status::DataLoss(std::string("damaged ") + what_ + " blob (trailing bytes)");
    return Status::Ok();
  }

 private:
  bool fail() {
    failed_ = true;
    return false;
  }
  std::span<const std::uint8_t> bytes_;
  const char* what_;
  std::size_t offset_ = 0;
  bool failed_ = false;
};

// A vertex is stored as it lies in memory (x, y as f64), so polygons and
// clouds are copied in bulk rather than value by value.
static_assert(sizeof(Point2) == 2 * sizeof(double) && std::is_standard_layout_v<Point2>);
static_assert(sizeof(Eigen::Vector3f) == 3 * sizeof(float));
constexpr std::size_t kVertexBytes = 2 * sizeof(double);
constexpr std::size_t kCloudPointBytes = 3 * sizeof(float) + 2 * sizeof(std::uint32_t);

void putPolygon(Writer& w, const Polygon2& polygon) {
  w.put<std::uint32_t>(static_cast<std::uint32_t>(polygon.size()));
  w.putRaw(polygon.data(), polygon.size() * kVertexBytes);
}

bool getPolygon(Reader& r, Polygon2& polygon) {
  std::uint32_t n = 0;
  std::span<const std::uint8_t> raw;
  if (!r.getCount(n, kVertexBytes) || !r.take(n * kVertexBytes, raw)) return false;
  polygon.resize(n);
  if (n) std::memcpy(polygon.data(), raw.data(), raw.size());
  return true;
}

void putShapes(Writer& w, const ObjectShapes& s) {
  putPolygon(w, s.footprint);
  for (double v : {s.obb.center.x, s.obb.center.y, s.obb.length_m, s.obb.width_m, s.obb.yaw_rad, s.centroid_2d.x,
                   s.centroid_2d.y, s.centroid_3d.x(), s.centroid_3d.y(), s.centroid_3d.z(), s.z_min_m, s.z_max_m}) {
    w.put(v);
  }
  w.put<std::uint64_t>(s.point_count);
}

bool getShapes(Reader& r, ObjectShapes& s) {
  std::uint64_t count = 0;
  const bool ok = getPolygon(r, s.footprint) && r.get(s.obb.center.x) && r.get(s.obb.center.y) &&
                  r.get(s.obb.length_m) && r.get(s.obb.width_m) && r.get(s.obb.yaw_rad) && r.get(s.centroid_2d.x) &&
                  r.get(s.centroid_2d.y) && r.get(s.centroid_3d.x()) && r.get(s.centroid_3d.y()) &&
                  r.get(s.centroid_3d.z()) && r.get(s.z_min_m) && r.get(s.z_max_m) && r.get(count);
  s.point_count = static_cast<std::size_t>(count);
  return ok;
}

}  // namespace

Bytes encodeCloud(const EvidenceCloud& cloud) {
  // Points are interleaved with their counts on disk but held in parallel
  // arrays: one pass over a pre-sized buffer with fixed-size copies.
  const std::size_t n = cloud.size();
  Bytes out(sizeof(std::uint32_t) + n * kCloudPointBytes);
  const auto count = static_cast<std::uint32_t>(n);
  std::memcpy(out.data(), &count, sizeof(count));
  std::uint8_t* p = out.data() + sizeof(count);
  // Empty count arrays mean "observed once, never contradicted" (evidence.h).
  const bool counted = cloud.observations.size() == n && cloud.contradictions.size() == n;
  for (std::size_t i = 0; i < n; ++i, p += kCloudPointBytes) {
    const std::uint32_t observations = counted ? cloud.observations[i] : 1;
    const std::uint32_t contradictions = counted ? cloud.contradictions[i] : 0;
    std::memcpy(p, cloud.points[i].data(), 3 * sizeof(float));
    std::memcpy(p + 12, &observations, sizeof(observations));
    std::memcpy(p + 16, &contradictions, sizeof(contradictions));
  }
  return out;
}

StatusOr<EvidenceCloud> decodeCloud(std::span<const std::uint8_t> bytes) {
  Reader r(bytes, "point cloud");
  EvidenceCloud cloud;
  std::uint32_t n = 0;
  std::span<const std::uint8_t> raw;
  if (r.getCount(n, kCloudPointBytes) && r.take(std::size_t{n} * kCloudPointBytes, raw)) {
    cloud.points.resize(n);
    cloud.observations.resize(n);
    cloud.contradictions.resize(n);
    const std::uint8_t* p = raw.data();
    for (std::uint32_t i = 0; i < n; ++i, p += kCloudPointBytes) {
      std::memcpy(cloud.points[i].data(), p, 3 * sizeof(float));
      std::memcpy(&cloud.observations[i], p + 12, sizeof(std::uint32_t));
      std::memcpy(&cloud.contradictions[i], p + 16, sizeof(std::uint32_t));
    }
  }
  SEMMAP_RETURN_IF_ERROR(r.finish());
  return cloud;
}

Bytes encodePolygon(const Polygon2& polygon) {
  Writer w;
  putPolygon(w, polygon);
  return w.take();
}

StatusOr<Polygon2> decodePolygon(std::span<const std::uint8_t> bytes) {
  Reader r(bytes, "footprint");
  Polygon2 polygon;
  (void)getPolygon(r, polygon);
  SEMMAP_RETURN_IF_ERROR(r.finish());
  return polygon;
}

Bytes encodeWindow(const ExistenceHistory& history) {
  Bytes out;
  for (bool hit : history.window()) out.push_back(hit ? 1 : 0);
  return out;
}

StatusOr<ExistenceHistory> decodeWindow(std::span<const std::uint8_t> bytes) {
  std::vector<bool> window;
  window.reserve(bytes.size());
  for (std::uint8_t b : bytes) {
    if (b > 1) return Status::DataLoss("damaged likelihood window blob (values must be 0 or 1)");
    window.push_back(b == 1);
  }
  return ExistenceHistory(std::move(window));
}

Bytes encodeLabelScores(const std::map<std::string, double>& scores) {
  Writer w;
  w.put<std::uint32_t>(static_cast<std::uint32_t>(scores.size()));
  for (const auto& [label, score] : scores) {
    w.putString(label);
    w.put(score);
  }
  return w.take();
}

StatusOr<std::map<std::string, double>> decodeLabelScores(std::span<const std::uint8_t> bytes) {
  Reader r(bytes, "label scores");
  std::map<std::string, double> scores;
  std::uint32_t n = 0;
  if (r.getCount(n, 12)) {
    for (std::uint32_t i = 0; i < n; ++i) {
      std::string label;
      double score = 0.0;
      if (!r.getString(label) || !r.get(score)) break;
      scores[label] = score;
    }
  }
  SEMMAP_RETURN_IF_ERROR(r.finish());
  return scores;
}

Bytes encodeSightings(const std::map<std::string, Sighting>& seen_by) {
  Writer w;
  w.put<std::uint32_t>(static_cast<std::uint32_t>(seen_by.size()));
  for (const auto& [robot, s] : seen_by) {
    w.putString(robot);
    w.put(s.first_seen_s);
    w.put(s.last_seen_s);
    w.put(s.observations);
  }
  return w.take();
}

StatusOr<std::map<std::string, Sighting>> decodeSightings(std::span<const std::uint8_t> bytes) {
  Reader r(bytes, "sightings");
  std::map<std::string, Sighting> seen_by;
  std::uint32_t n = 0;
  if (r.getCount(n, 28)) {
    for (std::uint32_t i = 0; i < n; ++i) {
      std::string robot;
      Sighting s;
      if (!r.getString(robot) || !r.get(s.first_seen_s) || !r.get(s.last_seen_s) || !r.get(s.observations)) break;
      seen_by[robot] = s;
    }
  }
  SEMMAP_RETURN_IF_ERROR(r.finish());
  return seen_by;
}

Bytes encodeObjectWithoutCloud(const MapObject& o) {
  Writer w;
  w.put(o.id.value);
  w.putString(o.label);
  w.putBytes(encodeLabelScores(o.label_scores));
  putShapes(w, o.shapes);
  w.putBytes(encodeWindow(o.existence));
  w.put(o.likelihood);
  w.put<std::int32_t>(o.merges_since_refinement);
  w.put(o.version);
  w.put(o.total_observations);
  w.put(o.first_seen_s);
  w.put(o.last_seen_s);
  w.putBytes(encodeSightings(o.seen_by));
  w.put(o.belief.logOdds());
  w.put<std::uint8_t>(o.belief.confirmed() ? 1 : 0);
  w.putBytes(encodeIds(o.seen_apart));
  w.put(o.last_changed_map_version);
  return w.take();
}

Bytes encodeIds(const std::vector<ObjectId>& ids) {
  Writer w;
  w.put<std::uint32_t>(static_cast<std::uint32_t>(ids.size()));
  for (ObjectId id : ids) w.put(id.value);
  return w.take();
}

StatusOr<std::vector<ObjectId>> decodeIds(std::span<const std::uint8_t> bytes) {
  Reader r(bytes, "object ids");
  std::vector<ObjectId> ids;
  std::uint32_t n = 0;
  if (r.getCount(n, sizeof(std::uint64_t))) {
    ids.resize(n);
    for (ObjectId& id : ids) r.get(id.value);
  }
  SEMMAP_RETURN_IF_ERROR(r.finish());
  if (!std::is_sorted(ids.begin(), ids.end()) || std::adjacent_find(ids.begin(), ids.end()) != ids.end()) {
    return Status::DataLoss("damaged object ids blob (not ascending)");
  }
  return ids;
}

Bytes encodeWalls(const std::vector<RememberedWall>& walls) {
  Writer w;
  w.put<std::uint32_t>(static_cast<std::uint32_t>(walls.size()));
  for (const RememberedWall& r : walls) {
    const WallPlane& p = r.plane;
    for (double v : {p.normal.x(), p.normal.y(), p.offset_m, p.along_min_m, p.along_max_m, p.z_min_m, p.z_max_m}) {
      w.put(v);
    }
    w.put<std::int32_t>(r.times_found);
    w.put<std::int32_t>(r.seen_through_in_a_row);
    w.put<std::uint64_t>(r.last_found);
  }
  // Since schema 10: each wall's heights, after all the walls.
  for (const RememberedWall& r : walls) {
    w.put<std::uint32_t>(static_cast<std::uint32_t>(r.plane.heights.size()));
    for (const auto& [stretch, range] : r.plane.heights) {
      w.put<std::int32_t>(stretch);
      w.put(range.z_min_m);
      w.put(range.z_max_m);
    }
  }
  return w.take();
}

namespace {

bool getHeights(Reader& r, std::map<int, HeightRange>& heights) {
  constexpr std::size_t kStretchBytes = sizeof(std::int32_t) + 2 * sizeof(double);
  std::uint32_t n = 0;
  if (!r.getCount(n, kStretchBytes)) return false;
  for (std::uint32_t i = 0; i < n; ++i) {
    std::int32_t stretch = 0;
    HeightRange range;
    if (!(r.get(stretch) && r.get(range.z_min_m) && r.get(range.z_max_m))) return false;
    if (!heights.emplace(stretch, range).second) return false;
  }
  return true;
}

bool possible(const std::map<int, HeightRange>& heights, const WallPlane& p) {
  return std::all_of(heights.begin(), heights.end(), [&](const auto& stretch) {
    const HeightRange& h = stretch.second;
    return std::isfinite(h.z_min_m) && std::isfinite(h.z_max_m) && h.z_min_m <= h.z_max_m && h.z_min_m >= p.z_min_m &&
           h.z_max_m <= p.z_max_m;
  });
}

}  // namespace

StatusOr<std::vector<RememberedWall>> decodeWalls(std::span<const std::uint8_t> bytes) {
  constexpr std::size_t kWallBytes = 7 * sizeof(double) + 2 * sizeof(std::int32_t) + sizeof(std::uint64_t);
  Reader r(bytes, "walls");
  std::vector<RememberedWall> walls;
  std::uint32_t n = 0;
  if (r.getCount(n, kWallBytes)) {
    walls.resize(n);
    for (RememberedWall& wall : walls) {
      WallPlane& p = wall.plane;
      double nx = 0.0, ny = 0.0;
      (void)(r.get(nx) && r.get(ny) && r.get(p.offset_m) && r.get(p.along_min_m) && r.get(p.along_max_m) &&
             r.get(p.z_min_m) && r.get(p.z_max_m) && r.get(wall.times_found) && r.get(wall.seen_through_in_a_row) &&
             r.get(wall.last_found));
      p.normal = Eigen::Vector2d(nx, ny);
    }
    if (!r.atEnd()) {  // blobs written before schema 10 end here: walls without heights
      for (RememberedWall& wall : walls) {
        if (!getHeights(r, wall.plane.heights)) return Status::DataLoss("damaged walls blob (wall heights)");
      }
    }
  }
  SEMMAP_RETURN_IF_ERROR(r.finish());
  for (const RememberedWall& wall : walls) {
    const WallPlane& p = wall.plane;
    const bool finite = std::isfinite(p.offset_m) && std::isfinite(p.along_min_m) && std::isfinite(p.along_max_m) &&
                        std::isfinite(p.z_min_m) && std::isfinite(p.z_max_m);
    if (!finite || !(std::abs(p.normal.norm() - 1.0) < 1e-6) || p.along_min_m > p.along_max_m ||
        p.z_min_m > p.z_max_m || wall.times_found < 1 || wall.seen_through_in_a_row < 0 || !possible(p.heights, p)) {
      return Status::DataLoss("damaged walls blob (a wall that cannot be)");
    }
  }
  return walls;
}

ExistenceBelief beliefBeforeTheFilter(double likelihood) {
  constexpr double kMin = 0.05, kMax = 0.95;  // a stored ratio of 0 or 1 is no certainty
  const double p = std::clamp(likelihood, kMin, kMax);
  return ExistenceBelief(std::log(p / (1.0 - p)), true);
}

StatusOr<MapObject> decodeObjectWithoutCloud(std::span<const std::uint8_t> bytes) {
  Reader r(bytes, "object");
  MapObject o;
  std::span<const std::uint8_t> scores, window, sightings;
  std::int32_t merges = 0;
  (void)(r.get(o.id.value) && r.getString(o.label) && r.getBytes(scores) && getShapes(r, o.shapes) && r.getBytes(window) &&
      r.get(o.likelihood) && r.get(merges) && r.get(o.version) && r.get(o.total_observations) &&
      r.get(o.first_seen_s) && r.get(o.last_seen_s) && r.getBytes(sightings));
  o.belief = beliefBeforeTheFilter(o.likelihood);
  std::span<const std::uint8_t> apart;
  if (!r.atEnd()) {  // written with the existence filter's state (schema 4 and later)
    double log_odds = 0.0;
    std::uint8_t confirmed = 0;
    if (r.get(log_odds) && r.get(confirmed) && r.getBytes(apart)) o.belief = ExistenceBelief(log_odds, confirmed != 0);
  }
  if (!r.atEnd()) r.get(o.last_changed_map_version);  // written since schema 7
  SEMMAP_RETURN_IF_ERROR(r.finish());
  if (!apart.empty()) {
    SEMMAP_ASSIGN_OR_RETURN(o.seen_apart, decodeIds(apart));
  }
  o.merges_since_refinement = merges;
  SEMMAP_ASSIGN_OR_RETURN(o.label_scores, decodeLabelScores(scores));
  SEMMAP_ASSIGN_OR_RETURN(o.existence, decodeWindow(window));
  SEMMAP_ASSIGN_OR_RETURN(o.seen_by, decodeSightings(sightings));
  return o;
}

}  // namespace semmap::storage::codec
