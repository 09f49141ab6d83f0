// Optional PostGIS: in a PostgreSQL database where the postgis extension is
// installed, the store keeps each object's footprint as geometry too, in
// object_footprints (map, id, label, version, likelihood, footprint) with a
// GiST index, for analysts' SQL and QGIS. Map coordinates, metres, SRID 0
// (a map's own frame; semmapctl export gives WGS84). Nothing else reads it.
#pragma once

#include <optional>
#include <string>

#include "semmap/core/status.h"
#include "semmap/core/types.h"
#include "semmap/storage/sql.h"

namespace semmap::storage {

// The quoted schema the postgis extension is installed in; nullopt without it.
StatusOr<std::optional<std::string>> postgisSchema(Database& db);

// Makes object_footprints if it is missing and fills it from the stored
// objects; instances opening one database at once take turns.
Status ensureFootprints(Database& db, const std::string& postgis);

// The footprint as WKT (a closed ring); empty for fewer than 3 vertices.
std::string footprintWkt(const Polygon2& footprint);

// The upsert, ?1 map, ?2 id, ?3 label, ?4 version, ?5 likelihood, ?6 WKT or NULL.
std::string upsertFootprintSql(const std::string& postgis);

}  // namespace semmap::storage
