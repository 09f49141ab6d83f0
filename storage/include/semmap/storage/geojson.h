// The map as a GeoJSON FeatureCollection: one Feature per object, its id the
// object's, geometry = footprint Polygon, properties = id, label, likelihood
// (the paper's), hits, misses, existence (probability), confirmed, obb
// {center, length_m, width_m, yaw_rad}, centroid_2d, centroid_3d, z_min_m,
// z_max_m, point_count (these always in the map frame, metres). Confirmed
// objects only, unless include_tentative. The coordinates are the map frame
// in metres (said in "coordinates_note"), or, for a georeferenced map, RFC
// 7946 WGS84 longitude / latitude ("frame": "WGS84", with the map's
// "georeference"). Also the reader used by eval, which takes either.
#pragma once

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "semmap/core/geometry2d.h"
#include "semmap/core/object_map.h"
#include "semmap/core/status.h"
#include "semmap/storage/georeference.h"

namespace semmap::storage {

// What a map export says about its coordinates (member "coordinates_note").
inline constexpr const char* kLocalFrameNote =
    "local map frame in metres (x, y of the map's axes), not RFC 7946 WGS84 longitude/latitude: a GIS tool "
    "reading this file as GeoJSON places it wrongly";

// What a WGS84 export says: its "frame" and "coordinates_note".
inline constexpr const char* kWgs84Frame = "WGS84";
inline constexpr const char* kWgs84Note =
    "RFC 7946 WGS84 longitude/latitude of the footprints; the properties obb, centroid_2d, centroid_3d, z_min_m "
    "and z_max_m are in the local map frame (metres) that the georeference places";

nlohmann::json mapToGeoJson(const ObjectMap& map, bool include_tentative = false);
StatusOr<nlohmann::json> mapToWgs84GeoJson(const ObjectMap& map, const GeoTransform& wgs84,
                                           bool include_tentative = false);
Status writeJsonFile(const std::string& path, const nlohmann::json& json);

// What eval needs from a map file.
struct MapFeature {
  std::string id;
  std::string label;
  Polygon2 footprint;
  OrientedBox2 obb;
  double likelihood = 0.0;
  bool confirmed = true;  // files without the property: every object was served
};

StatusOr<std::vector<MapFeature>> readMapGeoJson(const std::string& path);

}  // namespace semmap::storage
