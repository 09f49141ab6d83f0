#include "semmap/storage/geojson.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <optional>

namespace semmap::storage {
namespace {

nlohmann::json point(const Point2& p) { return {p.x, p.y}; }

nlohmann::json georeferenceToJson(const Georeference& g) {
  return {{"latitude_deg", g.latitude_deg},
          {"longitude_deg", g.longitude_deg},
          {"altitude_m", g.altitude_m},
          {"x_axis_heading_deg", g.x_axis_heading_deg}};
}

// The features; `place` gives a footprint vertex's coordinates.
template <typename Place>
StatusOr<nlohmann::json> features(const ObjectMap& map, bool include_tentative, Place&& place) {
  nlohmann::json out = nlohmann::json::array();
  for (const auto& [id, o] : map.objects()) {
    if (!include_tentative && !o.belief.confirmed()) continue;
    nlohmann::json ring = nlohmann::json::array();
    for (const Point2& p : o.shapes.footprint) {
      SEMMAP_ASSIGN_OR_RETURN(nlohmann::json placed, place(p));
      ring.push_back(std::move(placed));
    }
    if (!ring.empty()) ring.push_back(ring.front());  // GeoJSON rings are closed
    const auto& s = o.shapes;
    out.push_back({
        {"type", "Feature"},
        {"id", id.value},  // RFC 7946's feature identifier: GIS tools key features by it
        {"geometry", {{"type", "Polygon"}, {"coordinates", nlohmann::json::array({ring})}}},
        {"properties",
         {{"id", id.value},
          {"label", o.label},
          {"likelihood", o.likelihood},
          {"hits", o.existence.hits()},
          {"misses", o.existence.misses()},
          {"existence", o.belief.probability()},
          {"confirmed", o.belief.confirmed()},
          {"obb",
           {{"center", point(s.obb.center)},
            {"length_m", s.obb.length_m},
            {"width_m", s.obb.width_m},
            {"yaw_rad", s.obb.yaw_rad}}},
          {"centroid_2d", point(s.centroid_2d)},
          {"centroid_3d", {s.centroid_3d.x(), s.centroid_3d.y(), s.centroid_3d.z()}},
          {"z_min_m", s.z_min_m},
          {"z_max_m", s.z_max_m},
          {"point_count", s.point_count}}},
    });
  }
  return out;
}

}  // namespace

nlohmann::json mapToGeoJson(const ObjectMap& map, bool include_tentative) {
  StatusOr<nlohmann::json> f =
      features(map, include_tentative, [](const Point2& p) -> StatusOr<nlohmann::json> { return point(p); });
  // RFC 7946 coordinates are WGS84 longitude / latitude; these are not, and
  // the file says so for whoever opens it in a GIS tool.
  return {{"type", "FeatureCollection"},
          {"frame", "map"},
          {"units", "m"},
          {"coordinates_note", kLocalFrameNote},
          {"features", std::move(*f)}};
}

StatusOr<nlohmann::json> mapToWgs84GeoJson(const ObjectMap& map, const GeoTransform& wgs84, bool include_tentative) {
  SEMMAP_ASSIGN_OR_RETURN(nlohmann::json f,
                          features(map, include_tentative, [&](const Point2& p) -> StatusOr<nlohmann::json> {
                            SEMMAP_ASSIGN_OR_RETURN(const auto lon_lat_h, wgs84.toWgs84(p.x, p.y));
                            return nlohmann::json::array({lon_lat_h[0], lon_lat_h[1]});
                          }));
  // RFC 7946 wants a ring that crosses the antimeridian cut in two; no map
  // near it has been made yet, so it is refused rather than drawn round the
  // globe.
  for (const auto& feature : f) {
    double lo = 180.0, hi = -180.0;
    for (const auto& p : feature["geometry"]["coordinates"][0]) {
      lo = std::min(lo, p[0].get<double>());
      hi = std::max(hi, p[0].get<double>());
    }
    if (hi - lo > 180.0) {
      return Status::FailedPrecondition("object " + feature["id"].dump() +
                                        " crosses the antimeridian, which this WGS84 export cannot write yet; "
                                        "export it in the map frame (local_frame)");
    }
  }
  return nlohmann::json{{"type", "FeatureCollection"},
                        {"frame", kWgs84Frame},
                        {"georeference", georeferenceToJson(wgs84.georeference())},
                        {"coordinates_note", kWgs84Note},
                        {"features", std::move(f)}};
}

Status writeJsonFile(const std::string& path, const nlohmann::json& json) {
  // Write next to the target, then rename: a crash never leaves half a file.
  const std::string tmp = path + ".tmp";
  {
    std::ofstream out(tmp);
    if (!out) return Status::FailedPrecondition("cannot write " + tmp);
    out << json.dump(1) << "\n";
    if (!out) return Status::FailedPrecondition("write to " + tmp + " failed (disk full?)");
  }
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  if (ec) return Status::FailedPrecondition("cannot rename " + tmp + " to " + path + ": " + ec.message());
  return Status::Ok();
}

StatusOr<std::vector<MapFeature>> readMapGeoJson(const std::string& path) {
  std::ifstream in(path);
  if (!in) return Status::NotFound("cannot open map file " + path);
  std::vector<MapFeature> out;
  try {
    const auto j = nlohmann::json::parse(in);
    // A WGS84 export goes back to the map frame through its georeference.
    std::optional<GeoTransform> to_map;
    if (j.value("frame", std::string("map")) == kWgs84Frame) {
      const auto& g = j.at("georeference");
      StatusOr<GeoTransform> t =
          GeoTransform::create({g.at("latitude_deg").get<double>(), g.at("longitude_deg").get<double>(),
                                g.at("altitude_m").get<double>(), g.at("x_axis_heading_deg").get<double>()});
      if (!t.ok()) return t.status().withContext(path);
      to_map.emplace(std::move(*t));
    }
    for (const auto& f : j.at("features")) {
      MapFeature m;
      const auto& props = f.at("properties");
      m.id = props.at("id").dump();
      m.label = props.at("label").get<std::string>();
      m.likelihood = props.value("likelihood", 0.0);
      m.confirmed = props.value("confirmed", true);
      const auto& ring = f.at("geometry").at("coordinates").at(0);
      for (const auto& p : ring) {
        Point2 q{p.at(0).get<double>(), p.at(1).get<double>()};
        if (to_map) {
          if (!(std::abs(q.x) <= 180.0 && std::abs(q.y) < 90.0)) {
            return Status::InvalidArgument(path + ": feature " + f.value("id", nlohmann::json()).dump() +
                                           " has a position that is no WGS84 longitude / latitude");
          }
          // 2D positions: on the map's z = 0 plane, at the origin's altitude.
          StatusOr<std::array<double, 3>> xyz = to_map->toMap(q.x, q.y, to_map->georeference().altitude_m);
          if (!xyz.ok()) return xyz.status().withContext(path);
          q = {(*xyz)[0], (*xyz)[1]};
        }
        m.footprint.push_back(q);
      }
      if (m.footprint.size() > 1 && m.footprint.front() == m.footprint.back()) m.footprint.pop_back();
      // The OBB is recomputed from the footprint, so a file from another
      // mapper without an "obb" property is scored the same way.
      m.obb = minAreaRectangle(convexHull(m.footprint));
      out.push_back(std::move(m));
    }
  } catch (const nlohmann::json::exception& e) {
    return Status::InvalidArgument(path + ": not a semmap GeoJSON map: " + e.what());
  }
  return out;
}

}  // namespace semmap::storage
