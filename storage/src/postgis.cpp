#include "postgis.h"

#include <charconv>

#include "object_codec.h"

namespace semmap::storage {
namespace {

std::string quoted(const std::string& identifier) {
  std::string out = "\"";
  for (const char c : identifier) out += c == '"' ? std::string("\"\"") : std::string(1, c);
  return out + "\"";
}

void appendNumber(std::string& out, double v) {
  char buffer[32];
  out.append(buffer, std::to_chars(buffer, buffer + sizeof(buffer), v).ptr);
}

}  // namespace

StatusOr<std::optional<std::string>> postgisSchema(Database& db) {
  SEMMAP_ASSIGN_OR_RETURN(Statement s, db.prepare("SELECT n.nspname FROM pg_extension e JOIN pg_namespace n ON n.oid = "
                                                  "e.extnamespace WHERE e.extname = 'postgis'"));
  SEMMAP_ASSIGN_OR_RETURN(const bool installed, s.step());
  if (!installed) return std::optional<std::string>();
  return std::optional<std::string>(quoted(s.columnText(0)));
}

std::string footprintWkt(const Polygon2& footprint) {
  if (footprint.size() < 3) return "";
  std::string wkt = "POLYGON((";
  for (std::size_t i = 0; i <= footprint.size(); ++i) {
    const Point2& p = footprint[i % footprint.size()];
    if (i > 0) wkt += ", ";
    appendNumber(wkt, p.x);
    wkt += ' ';
    appendNumber(wkt, p.y);
  }
  return wkt + "))";
}

std::string upsertFootprintSql(const std::string& postgis) {
  return "INSERT INTO object_footprints (map, id, label, version, likelihood, footprint) VALUES (?1, ?2, ?3, ?4, ?5, " +
         postgis + ".ST_GeomFromText(?6, 0)) ON CONFLICT (map, id) DO UPDATE SET label = excluded.label, version = " +
         "excluded.version, likelihood = excluded.likelihood, footprint = excluded.footprint";
}

Status ensureFootprints(Database& db, const std::string& postgis) {
  SEMMAP_ASSIGN_OR_RETURN(Database::Transaction t, db.begin());
  SEMMAP_RETURN_IF_ERROR(db.exec("SELECT pg_advisory_xact_lock(hashtext('semmap.schema.' || current_schema()))"));
  {
    SEMMAP_ASSIGN_OR_RETURN(Statement exists, db.prepare("SELECT to_regclass('object_footprints') IS NOT NULL"));
    SEMMAP_ASSIGN_OR_RETURN(const bool row, exists.step());
    if (row && exists.columnInt(0) != 0) return t.commit();
  }
  SEMMAP_RETURN_IF_ERROR(db.exec(
      "CREATE TABLE object_footprints (map TEXT NOT NULL REFERENCES maps(name) ON DELETE CASCADE, id BIGINT NOT NULL, "
      "label TEXT NOT NULL, version BIGINT NOT NULL, likelihood DOUBLE PRECISION NOT NULL, footprint " +
      postgis + ".geometry(Polygon, 0), PRIMARY KEY (map, id)); CREATE INDEX object_footprints_footprint ON " +
      "object_footprints USING GIST (footprint)"));
  // The objects stored before: their footprints from the objects' blobs.
  SEMMAP_ASSIGN_OR_RETURN(Statement objects,
                          db.prepare("SELECT map, id, label, version, likelihood, footprint FROM objects"));
  SEMMAP_ASSIGN_OR_RETURN(Statement insert, db.prepare(upsertFootprintSql(postgis)));
  for (;;) {
    SEMMAP_ASSIGN_OR_RETURN(const bool row, objects.step());
    if (!row) break;
    SEMMAP_ASSIGN_OR_RETURN(const Polygon2 footprint, codec::decodePolygon(objects.columnBlob(5)));
    const std::string wkt = footprintWkt(footprint);
    insert.reset();
    insert.bind(1, objects.columnText(0))
        .bind(2, objects.columnInt(1))
        .bind(3, objects.columnText(2))
        .bind(4, objects.columnInt(3))
        .bind(5, objects.columnDouble(4));
    if (wkt.empty()) {
      insert.bindNull(6);
    } else {
      insert.bind(6, wkt);
    }
    SEMMAP_RETURN_IF_ERROR(insert.run());
  }
  return t.commit();
}

}  // namespace semmap::storage
