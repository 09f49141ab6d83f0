// Compact, versionless binary encodings of an object's parts for SQLite
// blobs: little-endian, length-prefixed, bounds-checked on decode (a damaged
// blob is DATA_LOSS, never a crash). Internal to storage.
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "semmap/core/object_map.h"
#include "semmap/core/status.h"
#include "semmap/core/wall_memory.h"

namespace semmap::storage::codec {

using Bytes = std::vector<std::uint8_t>;

Bytes encodeCloud(const EvidenceCloud& cloud);  // n, then n * (3 f32, u32 observations, u32 contradictions)
StatusOr<EvidenceCloud> decodeCloud(std::span<const std::uint8_t> bytes);

Bytes encodePolygon(const Polygon2& polygon);  // n, then n * (f64 x, f64 y)
StatusOr<Polygon2> decodePolygon(std::span<const std::uint8_t> bytes);

Bytes encodeWindow(const ExistenceHistory& history);  // one byte per observation, oldest first, 1 = hit
StatusOr<ExistenceHistory> decodeWindow(std::span<const std::uint8_t> bytes);

Bytes encodeLabelScores(const std::map<std::string, double>& scores);  // n, then n * (string, f64)
StatusOr<std::map<std::string, double>> decodeLabelScores(std::span<const std::uint8_t> bytes);

Bytes encodeSightings(const std::map<std::string, Sighting>& seen_by);  // n, then n * (string, f64, f64, u64)
StatusOr<std::map<std::string, Sighting>> decodeSightings(std::span<const std::uint8_t> bytes);

// The whole object but its cloud (change-log entries).
// The existence filter's state ends the blob; a blob written before it has
// none and gets beliefBeforeTheFilter().
Bytes encodeObjectWithoutCloud(const MapObject& object);
StatusOr<MapObject> decodeObjectWithoutCloud(std::span<const std::uint8_t> bytes);

// Ascending object ids (MapObject::seen_apart).
Bytes encodeIds(const std::vector<ObjectId>& ids);
StatusOr<std::vector<ObjectId>> decodeIds(std::span<const std::uint8_t> bytes);

// A map's remembered walls: n, then n * (7 f64 plane, i32, i32, u64).
Bytes encodeWalls(const std::vector<RememberedWall>& walls);
StatusOr<std::vector<RememberedWall>> decodeWalls(std::span<const std::uint8_t> bytes);

// For an object stored before the existence filter: it was served, so it is
// confirmed, with the paper's likelihood (clamped) as its probability.
ExistenceBelief beliefBeforeTheFilter(double likelihood);

}  // namespace semmap::storage::codec
