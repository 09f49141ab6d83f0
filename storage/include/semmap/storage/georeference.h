// Where a map lies on the Earth. A map's frame is metres with z up; its
// georeference places the frame's origin at a WGS84 position and says which
// compass heading its x axis points to, so that the map frame is the local
// east-north-up tangent plane at the origin, turned by that heading. PROJ
// does the geodesy (its topocentric conversion on the WGS84 ellipsoid).
#pragma once

#include <array>
#include <memory>
#include <optional>
#include <string>

#include "semmap/core/status.h"

namespace semmap::storage {

struct Georeference {
  double latitude_deg = 0.0;        // WGS84, (-90, 90): at a pole no heading is defined
  double longitude_deg = 0.0;       // WGS84, [-180, 180]
  double altitude_m = 0.0;          // of the map's z = 0 above the WGS84 ellipsoid
  double x_axis_heading_deg = 0.0;  // compass heading of +x, clockwise from north: 0 north, 90 east; [0, 360)

  // The message names `field` (e.g. "georeference"): out of range or not finite.
  Status validate(const std::string& field = "georeference") const;
  friend bool operator==(const Georeference&, const Georeference&) = default;
};

// Map frame <-> WGS84 for one georeference. Holds a PROJ context of its own:
// one per thread (PROJ objects are not thread-safe); cheap to create.
class GeoTransform {
 public:
  static StatusOr<GeoTransform> create(const Georeference& georeference);
  GeoTransform(GeoTransform&&) noexcept;
  GeoTransform& operator=(GeoTransform&&) noexcept;
  ~GeoTransform();

  // {longitude_deg, latitude_deg, ellipsoidal height m} of a map point.
  StatusOr<std::array<double, 3>> toWgs84(double x, double y, double z = 0.0) const;
  // The map point {x, y, z} of a WGS84 position.
  StatusOr<std::array<double, 3>> toMap(double longitude_deg, double latitude_deg, double height_m = 0.0) const;
  const Georeference& georeference() const { return georeference_; }

 private:
  struct Proj;
  GeoTransform(Georeference georeference, std::unique_ptr<Proj> proj);
  Georeference georeference_;
  std::unique_ptr<Proj> proj_;
};

}  // namespace semmap::storage
