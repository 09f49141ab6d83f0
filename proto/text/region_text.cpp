#include "region_text.h"

#include <cctype>
#include <charconv>
#include <cmath>
#include <string_view>
#include <vector>

namespace semmap::text {
namespace {

std::string_view trim(std::string_view s) {
  while (!s.empty() && s.front() == ' ') s.remove_prefix(1);
  while (!s.empty() && s.back() == ' ') s.remove_suffix(1);
  return s;
}

void setPoint(double x, double y, v1::Point2* out) {
  out->set_x(x);
  out->set_y(y);
}

}  // namespace

StatusOr<std::vector<double>> numbers(const std::string& text, const std::string& option, const std::string& shape) {
  std::vector<double> values;
  std::size_t start = 0;
  for (;;) {
    const std::size_t end = text.find(',', start);
    const std::string_view part =
        trim(std::string_view(text).substr(start, end == std::string::npos ? std::string::npos : end - start));
    double value = 0.0;
    const auto [stop, error] = std::from_chars(part.data(), part.data() + part.size(), value);
    if (part.empty() || error != std::errc() || stop != part.data() + part.size() || !std::isfinite(value)) {
      return Status::InvalidArgument(option + ": expected " + shape + ", got \"" + text + "\"");
    }
    values.push_back(value);
    if (end == std::string::npos) return values;
    start = end + 1;
  }
}

Status fillRegion(const RegionText& t, v1::ObjectFilter* filter) {
  const std::string p = t.prefix;
  const int regions = int{t.box.has_value()} + int{t.circle.has_value()} + int{t.polygon.has_value()};
  if (regions > 1)
    return Status::InvalidArgument("give at most one region: " + p + "box, " + p + "circle or " + p + "polygon");
  v1::Region* region = filter->mutable_region();
  if (t.box) {
    SEMMAP_ASSIGN_OR_RETURN(const std::vector<double> v,
                            numbers(*t.box, p + "box", "4 comma-separated numbers XMIN,YMIN,XMAX,YMAX"));
    if (v.size() != 4) {
      return Status::InvalidArgument(p + "box: expected 4 comma-separated numbers XMIN,YMIN,XMAX,YMAX, got " +
                                     std::to_string(v.size()));
    }
    setPoint(v[0], v[1], region->mutable_box()->mutable_min());
    setPoint(v[2], v[3], region->mutable_box()->mutable_max());
  } else if (t.circle) {
    SEMMAP_ASSIGN_OR_RETURN(const std::vector<double> v,
                            numbers(*t.circle, p + "circle", "3 comma-separated numbers X,Y,RADIUS"));
    if (v.size() != 3) {
      return Status::InvalidArgument(p + "circle: expected 3 comma-separated numbers X,Y,RADIUS, got " +
                                     std::to_string(v.size()));
    }
    setPoint(v[0], v[1], region->mutable_circle()->mutable_center());
    region->mutable_circle()->set_radius_m(v[2]);
  } else if (t.polygon) {
    SEMMAP_ASSIGN_OR_RETURN(
        const std::vector<double> v,
        numbers(*t.polygon, p + "polygon", "an even number of comma-separated numbers X1,Y1,X2,Y2,..."));
    if (v.size() % 2 != 0 || v.size() < 6) {
      return Status::InvalidArgument(p + "polygon: expected at least 3 vertices as X1,Y1,X2,Y2,X3,Y3,..., got " +
                                     std::to_string(v.size()) + " numbers");
    }
    for (std::size_t i = 0; i < v.size(); i += 2) setPoint(v[i], v[i + 1], region->mutable_polygon()->add_vertices());
  } else {
    filter->clear_region();
  }
  if (!t.test) return Status::Ok();
  // region_test= as a parameter, --region-test as an option.
  const std::string test_name = p.empty() ? "region_test" : p + "region-test";
  if (regions == 0) {
    return Status::InvalidArgument(test_name + ": give a region too (" + p + "box, " + p + "circle or " + p +
                                   "polygon)");
  }
  std::string upper;
  for (char c : *t.test) upper += static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  v1::Region::Test value;
  if (!v1::Region::Test_Parse(upper, &value)) {
    return Status::InvalidArgument(test_name + ": expected centroid, intersects or within, got \"" + *t.test + "\"");
  }
  filter->mutable_region()->set_test(value);
  return Status::Ok();
}

}  // namespace semmap::text
