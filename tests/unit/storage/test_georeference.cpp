// The georeference: which way the map's axes point on the Earth, PROJ's
// placement checked against the closed-form local tangent plane, the round
// trip, the checks, and the WGS84 GeoJSON that eval reads back.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>

#include "semmap/storage/geojson.h"
#include "semmap/storage/georeference.h"

namespace semmap::storage {
namespace {

using ::testing::HasSubstr;

constexpr double kA = 6378137.0;          // WGS84 semi-major axis, m
constexpr double kE2 = 6.69437999014e-3;  // WGS84 first eccentricity squared
constexpr double kRad = M_PI / 180.0;

// Metres east and north of `origin` of a WGS84 position near it, from the
// ellipsoid's radii of curvature at the origin's altitude, with no PROJ
// involved (to about d^2 / R: a tenth of a millimetre within 100 m).
std::array<double, 2> eastNorthOf(const Georeference& origin, double lon_deg, double lat_deg) {
  const double phi = origin.latitude_deg * kRad;
  const double w = std::sqrt(1.0 - kE2 * std::sin(phi) * std::sin(phi));
  const double meridian = kA * (1.0 - kE2) / (w * w * w) + origin.altitude_m, prime = kA / w + origin.altitude_m;
  return {(lon_deg - origin.longitude_deg) * kRad * prime * std::cos(phi),
          (lat_deg - origin.latitude_deg) * kRad * meridian};
}

GeoTransform transformFor(const Georeference& g) {
  StatusOr<GeoTransform> t = GeoTransform::create(g);
  EXPECT_TRUE(t.ok()) << t.status();
  return std::move(t).value();
}

TEST(Georeference, TheXAxisPointsToItsHeadingAndYIsNinetyDegreesCounterClockwise) {
  const Georeference munich{48.137154, 11.576124, 519.25, 0.0};
  for (const double heading : {0.0, 30.0, 90.0, 200.0, 359.0}) {
    Georeference g = munich;
    g.x_axis_heading_deg = heading;
    const GeoTransform t = transformFor(g);
    const double h = heading * kRad;
    for (const auto& [x, y] : std::vector<std::array<double, 2>>{{10, 0}, {0, 10}, {-3.5, 7.25}, {80, -60}}) {
      const auto wgs84 = t.toWgs84(x, y).value();
      const auto en = eastNorthOf(g, wgs84[0], wgs84[1]);
      // +x is (sin h, cos h) in east / north; +y is +x turned 90 degrees left.
      EXPECT_NEAR(en[0], x * std::sin(h) - y * std::cos(h), 1e-3) << "heading " << heading << " x " << x << " y " << y;
      EXPECT_NEAR(en[1], x * std::cos(h) + y * std::sin(h), 1e-3) << "heading " << heading << " x " << x << " y " << y;
    }
  }
  const GeoTransform north = transformFor(munich);
  const auto origin = north.toWgs84(0, 0, 0).value();
  EXPECT_NEAR(origin[0], munich.longitude_deg, 1e-12);
  EXPECT_NEAR(origin[1], munich.latitude_deg, 1e-12);
  EXPECT_NEAR(origin[2], munich.altitude_m, 1e-6) << "z = 0 is the origin's altitude";
  EXPECT_NEAR(north.toWgs84(0, 0, 2.5).value()[2], munich.altitude_m + 2.5, 1e-6);
}

TEST(Georeference, MapToWgs84AndBackIsExactToAMicrometreAnywhere) {
  for (const Georeference& g :
       {Georeference{48.137154, 11.576124, 519.25, 30.5}, Georeference{-33.8568, 151.2153, 3.0, 250.0},
        Georeference{64.1466, -21.9426, 0, 0}, Georeference{0.0, -179.9999, -20.0, 90.0}}) {
    const GeoTransform t = transformFor(g);
    for (const auto& p : std::vector<std::array<double, 3>>{{0, 0, 0}, {1.25, -3.5, 0.8}, {950, 420, 12}}) {
      const auto wgs84 = t.toWgs84(p[0], p[1], p[2]).value();
      const auto back = t.toMap(wgs84[0], wgs84[1], wgs84[2]).value();
      for (int i = 0; i < 3; ++i) EXPECT_NEAR(back[i], p[i], 1e-6) << g.latitude_deg << " " << i;
    }
  }
}

TEST(Georeference, OutOfRangeValuesAreRefusedNamingTheField) {
  const Georeference good{48.1, 11.5, 500, 10};
  EXPECT_TRUE(good.validate().ok());
  auto refused = [&](Georeference g) { return g.validate("create.georeference").message(); };
  Georeference g = good;
  g.latitude_deg = -90.5;
  EXPECT_THAT(refused(g), HasSubstr("create.georeference.latitude_deg must be in (-90, 90) (got -90.5)"));
  g = good;
  g.longitude_deg = std::nan("");
  EXPECT_THAT(refused(g), HasSubstr("longitude_deg must be in [-180, 180]"));
  g = good;
  g.altitude_m = 2e5;
  EXPECT_THAT(refused(g), HasSubstr("altitude_m must be within 100 km of the ellipsoid"));
  g = good;
  g.x_axis_heading_deg = 360.0;
  EXPECT_THAT(refused(g), HasSubstr("x_axis_heading_deg must be in [0, 360), clockwise from north (got 360)"));
  EXPECT_EQ(GeoTransform::create(g).status().code(), StatusCode::kInvalidArgument);
}

TEST(Georeference, AWgs84ExportSaysSoAndEvalReadsItBackInTheMapFrame) {
  ObjectMap map;
  MapObject o;
  o.label = "Mug";
  o.shapes.footprint = {{1.0, 2.0}, {1.2, 2.0}, {1.2, 2.3}, {1.0, 2.3}};
  const ObjectId id = map.insert(o);
  const Georeference g{48.137154, 11.576124, 519.25, 30.5};
  const GeoTransform t = transformFor(g);
  const StatusOr<nlohmann::json> exported = mapToWgs84GeoJson(map, t);
  ASSERT_TRUE(exported.ok()) << exported.status();
  EXPECT_EQ((*exported)["frame"], "WGS84");
  EXPECT_EQ((*exported)["georeference"]["x_axis_heading_deg"], 30.5);
  const auto& feature = (*exported)["features"][0];
  EXPECT_EQ(feature["id"], id.value);
  const auto& first = feature["geometry"]["coordinates"][0][0];
  const auto expected = t.toWgs84(1.0, 2.0).value();
  EXPECT_DOUBLE_EQ(first[0].get<double>(), expected[0]);
  EXPECT_DOUBLE_EQ(first[1].get<double>(), expected[1]);
  EXPECT_EQ(feature["properties"]["centroid_2d"], mapToGeoJson(map)["features"][0]["properties"]["centroid_2d"])
      << "the properties stay in the map frame";

  const std::string path = std::string(::testing::TempDir()) + "/wgs84-export.geojson";
  ASSERT_TRUE(writeJsonFile(path, *exported).ok());
  const StatusOr<std::vector<MapFeature>> read = readMapGeoJson(path);
  ASSERT_TRUE(read.ok()) << read.status();
  ASSERT_EQ(read->size(), 1u);
  ASSERT_EQ(read->front().footprint.size(), 4u);
  for (std::size_t i = 0; i < 4; ++i) {
    EXPECT_NEAR(read->front().footprint[i].x, o.shapes.footprint[i].x, 1e-6);
    EXPECT_NEAR(read->front().footprint[i].y, o.shapes.footprint[i].y, 1e-6);
  }
  std::filesystem::remove(path);
}

TEST(Georeference, AFootprintAcrossTheAntimeridianIsRefusedAndAFileOutOfRangeIsAnError) {
  ObjectMap map;
  MapObject o;
  o.label = "Box";
  o.shapes.footprint = {{-1.0, -1.0}, {1.0, -1.0}, {1.0, 1.0}, {-1.0, 1.0}};
  map.insert(o);
  const GeoTransform fiji = transformFor({-17.0, 179.999995, 0.0, 90.0});  // x points east, across 180
  const StatusOr<nlohmann::json> exported = mapToWgs84GeoJson(map, fiji);
  EXPECT_EQ(exported.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_THAT(exported.status().message(), HasSubstr("crosses the antimeridian"));

  nlohmann::json file = mapToWgs84GeoJson(map, transformFor({48.1, 11.5, 0.0, 0.0})).value();
  file["features"][0]["geometry"]["coordinates"][0][0][0] = 400.0;
  const std::string path = std::string(::testing::TempDir()) + "/wgs84-bad.geojson";
  ASSERT_TRUE(writeJsonFile(path, file).ok());
  const auto read = readMapGeoJson(path);
  EXPECT_EQ(read.status().code(), StatusCode::kInvalidArgument);
  EXPECT_THAT(read.status().message(), HasSubstr("no WGS84 longitude / latitude"));
  file.erase("georeference");
  ASSERT_TRUE(writeJsonFile(path, file).ok());
  EXPECT_EQ(readMapGeoJson(path).status().code(), StatusCode::kInvalidArgument)
      << "a WGS84 file needs its georeference";
  std::filesystem::remove(path);
}

}  // namespace
}  // namespace semmap::storage
