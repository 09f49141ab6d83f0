#include "semmap/storage/georeference.h"

#include <proj.h>

#include <cmath>
#include <cstdio>
#include <string>

namespace semmap::storage {
namespace {

// Farther from the ellipsoid than any place a map is made (the deepest
// trench is 11 km down; 100 km up is space).
constexpr double kMaxAbsAltitudeM = 1e5;

std::string number(double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.12g", v);
  return buf;
}

}  // namespace

Status Georeference::validate(const std::string& field) const {
  auto bad = [&](const std::string& name, double v, const std::string& range) {
    return Status::InvalidArgument(field + "." + name + " must be " + range + " (got " + number(v) + ")");
  };
  // At a pole "clockwise from north" means nothing.
  if (!(latitude_deg > -90.0 && latitude_deg < 90.0)) return bad("latitude_deg", latitude_deg, "in (-90, 90)");
  if (!(longitude_deg >= -180.0 && longitude_deg <= 180.0)) {
    return bad("longitude_deg", longitude_deg, "in [-180, 180]");
  }
  if (!(std::abs(altitude_m) <= kMaxAbsAltitudeM))
    return bad("altitude_m", altitude_m, "within 100 km of the ellipsoid");
  if (!(x_axis_heading_deg >= 0.0 && x_axis_heading_deg < 360.0)) {
    return bad("x_axis_heading_deg", x_axis_heading_deg, "in [0, 360), clockwise from north");
  }
  return Status::Ok();
}

struct GeoTransform::Proj {
  PJ_CONTEXT* context = nullptr;
  PJ* enu = nullptr;  // WGS84 degrees (lon, lat, h) -> east, north, up at the origin
  ~Proj() {
    if (enu) proj_destroy(enu);
    if (context) proj_context_destroy(context);
  }
};

StatusOr<GeoTransform> GeoTransform::create(const Georeference& georeference) {
  SEMMAP_RETURN_IF_ERROR(georeference.validate());
  auto proj = std::make_unique<Proj>();
  proj->context = proj_context_create();
  if (!proj->context) return Status::Internal("PROJ: cannot create a context");
  proj_log_level(proj->context, PJ_LOG_NONE);  // errors come back as Status values, not on stderr
  // Degrees in, geocentric on WGS84, then topocentric (ENU) at the origin;
  // none of it needs PROJ's database or grids.
  const std::string pipeline =
      "+proj=pipeline +step +proj=unitconvert +xy_in=deg +xy_out=rad +step +proj=cart +ellps=WGS84 "
      "+step +proj=topocentric +ellps=WGS84 +lat_0=" +
      number(georeference.latitude_deg) + " +lon_0=" + number(georeference.longitude_deg) +
      " +h_0=" + number(georeference.altitude_m);
  proj->enu = proj_create(proj->context, pipeline.c_str());
  if (!proj->enu) {
    return Status::Internal(std::string("PROJ refused the topocentric pipeline: ") +
                            proj_context_errno_string(proj->context, proj_context_errno(proj->context)));
  }
  return GeoTransform(georeference, std::move(proj));
}

GeoTransform::GeoTransform(Georeference georeference, std::unique_ptr<Proj> proj)
    : georeference_(georeference), proj_(std::move(proj)) {}
GeoTransform::GeoTransform(GeoTransform&&) noexcept = default;
GeoTransform& GeoTransform::operator=(GeoTransform&&) noexcept = default;
GeoTransform::~GeoTransform() = default;

StatusOr<std::array<double, 3>> GeoTransform::toWgs84(double x, double y, double z) const {
  // The map's x axis points to the compass heading h; y is 90 degrees
  // counter-clockwise of it (z up, right-handed).
  const double h = georeference_.x_axis_heading_deg * M_PI / 180.0;
  const double east = x * std::sin(h) - y * std::cos(h);
  const double north = x * std::cos(h) + y * std::sin(h);
  proj_errno_reset(proj_->enu);
  const PJ_COORD out = proj_trans(proj_->enu, PJ_INV, proj_coord(east, north, z, 0.0));
  if (proj_errno(proj_->enu) != 0 || !std::isfinite(out.v[0]) || !std::isfinite(out.v[1])) {
    return Status::InvalidArgument("PROJ cannot place map point (" + number(x) + ", " + number(y) + ") on WGS84");
  }
  return std::array<double, 3>{out.v[0], out.v[1], out.v[2]};
}

StatusOr<std::array<double, 3>> GeoTransform::toMap(double longitude_deg, double latitude_deg, double height_m) const {
  proj_errno_reset(proj_->enu);
  const PJ_COORD enu = proj_trans(proj_->enu, PJ_FWD, proj_coord(longitude_deg, latitude_deg, height_m, 0.0));
  if (proj_errno(proj_->enu) != 0 || !std::isfinite(enu.v[0]) || !std::isfinite(enu.v[1])) {
    return Status::InvalidArgument("PROJ cannot place WGS84 (" + number(longitude_deg) + ", " + number(latitude_deg) +
                                   ") in the map frame");
  }
  const double h = georeference_.x_axis_heading_deg * M_PI / 180.0;
  const double east = enu.v[0], north = enu.v[1];
  return std::array<double, 3>{east * std::sin(h) + north * std::cos(h), -east * std::cos(h) + north * std::sin(h),
                               enu.v[2]};
}

}  // namespace semmap::storage
