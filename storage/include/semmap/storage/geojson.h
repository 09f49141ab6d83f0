// The map as a GeoJSON FeatureCollection (map frame, metres): one Feature per
// object, geometry = footprint Polygon, properties = id, label, likelihood
// (the paper's), hits, misses, existence (probability), confirmed, obb
// {center, length_m, width_m, yaw_rad}, centroid_2d, centroid_3d, z_min_m,
// z_max_m, point_count. Confirmed objects only, unless include_tentative.
// Also the reader used by eval.
#pragma once

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "semmap/core/geometry2d.h"
#include "semmap/core/object_map.h"
#include "semmap/core/status.h"

namespace semmap::storage {

nlohmann::json mapToGeoJson(const ObjectMap& map, bool include_tentative = false);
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
