#include "semmap/core/geometry2d.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <numeric>

#include "geometry_adapters.h"

namespace semmap {
namespace {

namespace bg = boost::geometry;
using geo::toBg;

Point2 rotate(const Point2& p, double c, double s) { return {c * p.x - s * p.y, s * p.x + c * p.y}; }

geo::Linestring closedBoundary(const Polygon2& p, double max_segment_m) {
  geo::Linestring ring(p.begin(), p.end());
  if (!p.empty()) ring.push_back(p.front());
  geo::Linestring dense;
  bg::densify(ring, dense, max_segment_m);
  return dense;
}

// The points that can be hull vertices: all but those strictly inside the
// octagon of the extremes along x, y, x + y and x - y (Akl and Toussaint's
// filter). The extremes lie on the hull, so the octagon is inside it, and a
// point strictly inside it is strictly inside the hull: the hull of what is
// left is the same hull. A point within rounding of an octagon edge stays.
// Object and plane clouds are filled areas: most of their points go.
std::vector<Point2> hullCandidates(const std::vector<Point2>& points) {
  constexpr std::size_t kWorthFiltering = 32;
  if (points.size() < kWorthFiltering) return points;
  // Extremes in counter-clockwise order of their directions: +x, +x+y, +y,
  // -x+y, -x, -x-y, -y, +x-y, each the first point that attains it: the
  // largest and smallest of x, x + y, y and y - x (exact: negating is).
  std::array<double, 4> most, least;
  std::array<std::size_t, 4> at_most{}, at_least{};
  double scale = 0.0;
  for (std::size_t i = 0; i < points.size(); ++i) {
    const Point2& p = points[i];
    scale = std::max({scale, std::abs(p.x), std::abs(p.y)});
    const std::array<double, 4> v = {p.x, p.x + p.y, p.y, p.y - p.x};
    for (std::size_t d = 0; d < 4; ++d) {
      if (i == 0 || v[d] > most[d]) most[d] = v[d], at_most[d] = i;
      if (i == 0 || v[d] < least[d]) least[d] = v[d], at_least[d] = i;
    }
  }
  const std::array<std::size_t, 8> extreme = {at_most[0],  at_most[1],  at_most[2],  at_most[3],
                                              at_least[0], at_least[1], at_least[2], at_least[3]};
  std::vector<Point2> octagon;
  for (std::size_t e : extreme) {
    if (octagon.empty() || !(points[e] == octagon.back())) octagon.push_back(points[e]);
  }
  while (octagon.size() > 1 && octagon.front() == octagon.back()) octagon.pop_back();
  if (octagon.size() < 3) return points;
  // Cross products of coordinates up to `scale` carry rounding errors of
  // about 1e-16 scale^2: far above that counts as inside.
  const double margin = 1e-9 * std::max(scale * scale, 1e-12);
  // The octagon's edges as start and direction, repeated up to 8 (a
  // repeated edge repeats a test): a fixed loop without branches.
  constexpr std::size_t kEdges = 8;
  std::array<double, kEdges> ax, ay, ex, ey;
  for (std::size_t i = 0; i < kEdges; ++i) {
    const std::size_t from = i % octagon.size();
    const Point2& a = octagon[from];
    const Point2& b = octagon[(from + 1) % octagon.size()];
    ax[i] = a.x, ay[i] = a.y, ex[i] = b.x - a.x, ey[i] = b.y - a.y;
  }
  std::vector<Point2> out;
  out.reserve(points.size() / 4 + octagon.size());
  for (const Point2& p : points) {
    bool inside = true;
    for (std::size_t i = 0; i < kEdges; ++i) inside &= ex[i] * (p.y - ay[i]) - ey[i] * (p.x - ax[i]) > margin;
    if (!inside) out.push_back(p);
  }
  return out;
}

}  // namespace

std::array<Point2, 4> OrientedBox2::corners() const {
  const double c = std::cos(yaw_rad), s = std::sin(yaw_rad);
  const double hl = 0.5 * length_m, hw = 0.5 * width_m;
  std::array<Point2, 4> out;
  const std::array<Point2, 4> local = {Point2{-hl, -hw}, Point2{hl, -hw}, Point2{hl, hw}, Point2{-hl, hw}};
  for (std::size_t i = 0; i < 4; ++i) {
    const Point2 r = rotate(local[i], c, s);
    out[i] = {center.x + r.x, center.y + r.y};
  }
  return out;
}

Polygon2 OrientedBox2::polygon() const {
  const auto c = corners();
  return Polygon2(c.begin(), c.end());
}

Polygon2 convexHull(const std::vector<Point2>& points) {
  if (points.empty()) return {};
  const std::vector<Point2> candidates = hullCandidates(points);
  bg::model::multi_point<Point2> mp(candidates.begin(), candidates.end());
  geo::Polygon hull;
  bg::convex_hull(mp, hull);
  Polygon2 out(hull.outer().begin(), hull.outer().end());
  // Boost may close the ring for degenerate input; Polygon2 is open.
  if (out.size() > 1 && out.front() == out.back()) out.pop_back();
  return out;
}

OrientedBox2 minAreaRectangle(const Polygon2& hull) {
  OrientedBox2 best;
  const std::size_t n = hull.size();
  if (n == 0) return best;
  if (n == 1) {
    best.center = hull[0];
    return best;
  }
  // Rotating calipers: for each hull edge direction e_i keep the antipodal
  // extremes (max along e, max along the normal, min along e) as indices that
  // only advance, so the whole sweep is O(n).
  auto dot = [](const Point2& a, double ux, double uy) { return a.x * ux + a.y * uy; };
  std::size_t i_far = 0, i_top = 0, i_near = 0;
  double best_area = std::numeric_limits<double>::infinity();
  for (std::size_t i = 0; i < n; ++i) {
    const Point2& p0 = hull[i];
    const Point2& p1 = hull[(i + 1) % n];
    double ux = p1.x - p0.x, uy = p1.y - p0.y;
    const double len = std::hypot(ux, uy);
    if (len < 1e-12) continue;
    ux /= len;
    uy /= len;
    const double nx = -uy, ny = ux;  // inward normal for a CCW hull
    if (i == 0) {
      i_far = i_near = i_top = 0;
      for (std::size_t j = 0; j < n; ++j) {
        if (dot(hull[j], ux, uy) > dot(hull[i_far], ux, uy)) i_far = j;
        if (dot(hull[j], nx, ny) > dot(hull[i_top], nx, ny)) i_top = j;
      }
      i_near = i_top;
      for (std::size_t j = 0; j < n; ++j) {
        if (dot(hull[j], ux, uy) < dot(hull[i_near], ux, uy)) i_near = j;
      }
    } else {
      while (dot(hull[(i_far + 1) % n], ux, uy) > dot(hull[i_far], ux, uy) + 1e-15) i_far = (i_far + 1) % n;
      while (dot(hull[(i_top + 1) % n], nx, ny) > dot(hull[i_top], nx, ny) + 1e-15) i_top = (i_top + 1) % n;
      while (dot(hull[(i_near + 1) % n], ux, uy) < dot(hull[i_near], ux, uy) - 1e-15) i_near = (i_near + 1) % n;
    }
    const double e_min = dot(hull[i_near], ux, uy), e_max = dot(hull[i_far], ux, uy);
    const double n_min = dot(p0, nx, ny), n_max = dot(hull[i_top], nx, ny);
    const double area = (e_max - e_min) * (n_max - n_min);
    if (area < best_area - 1e-15) {
      best_area = area;
      const double ce = 0.5 * (e_min + e_max), cn = 0.5 * (n_min + n_max);
      best.center = {ce * ux + cn * nx, ce * uy + cn * ny};
      double length = e_max - e_min, width = n_max - n_min, yaw = std::atan2(uy, ux);
      if (width > length) {
        std::swap(length, width);
        yaw += M_PI / 2.0;
      }
      // Yaw of an undirected axis: normalise to [-pi/2, pi/2).
      yaw = std::remainder(yaw, M_PI);
      if (yaw >= M_PI / 2.0) yaw -= M_PI;
      best.length_m = length;
      best.width_m = width;
      best.yaw_rad = yaw;
    }
  }
  if (!std::isfinite(best_area)) best.center = hull[0];
  return best;
}

double polygonArea(const Polygon2& polygon) {
  if (polygon.size() < 3) return 0.0;
  return std::abs(bg::area(toBg(polygon)));
}

bool polygonIsSimple(const Polygon2& polygon) {
  if (polygon.size() < 3) return false;
  // is_valid, not is_simple: Boost's is_simple does not test areal
  // geometries for crossing edges.
  return bg::is_valid(toBg(polygon));
}

Point2 polygonCentroid(const Polygon2& polygon) {
  if (polygon.empty()) return {};
  if (polygonArea(polygon) > 1e-12) {
    Point2 c;
    bg::centroid(toBg(polygon), c);
    return c;
  }
  Point2 mean;
  for (const Point2& p : polygon) {
    mean.x += p.x;
    mean.y += p.y;
  }
  mean.x /= static_cast<double>(polygon.size());
  mean.y /= static_cast<double>(polygon.size());
  return mean;
}

double intersectionArea(const Polygon2& a, const Polygon2& b) {
  if (a.size() < 3 || b.size() < 3) return 0.0;
  geo::MultiPolygon out;
  bg::intersection(toBg(a), toBg(b), out);
  return std::abs(bg::area(out));
}

double intersectionOverUnion(const Polygon2& a, const Polygon2& b) {
  const double inter = intersectionArea(a, b);
  const double uni = polygonArea(a) + polygonArea(b) - inter;
  return uni > 0.0 ? inter / uni : 0.0;
}

bool polygonsIntersect(const Polygon2& a, const Polygon2& b) {
  if (a.empty() || b.empty()) return false;
  if (a.size() < 3 || b.size() < 3) return polygonDistance(a, b) == 0.0;
  return bg::intersects(toBg(a), toBg(b));
}

bool polygonContains(const Polygon2& polygon, const Point2& p) {
  if (polygon.size() < 3) return false;
  return bg::covered_by(p, toBg(polygon));
}

bool polygonCoveredBy(const Polygon2& inner, const Polygon2& outer) {
  if (inner.size() < 3 || outer.size() < 3) return false;
  return bg::covered_by(toBg(inner), toBg(outer));
}

double hausdorffDistance(const Polygon2& a, const Polygon2& b, double max_segment_m) {
  if (a.empty() || b.empty()) return std::numeric_limits<double>::infinity();
  const geo::Linestring la = closedBoundary(a, max_segment_m), lb = closedBoundary(b, max_segment_m);
  // Directed distance from every densified vertex of one boundary to the
  // other boundary (a segment distance, not just its vertices).
  auto directed = [](const geo::Linestring& from, const geo::Linestring& to) {
    double worst = 0.0;
    for (const Point2& p : from) worst = std::max(worst, bg::distance(p, to));
    return worst;
  };
  return std::max(directed(la, lb), directed(lb, la));
}

namespace {

// A polygon with at least 3 vertices as Boost's polygon, in a buffer of
// this thread's that is reused (`slot` 0 or 1, for two at once): the
// distance queries below run per candidate object and would otherwise
// allocate each time.
const geo::Polygon& scratchPolygon(const Polygon2& p, int slot) {
  thread_local std::array<geo::Polygon, 2> scratch;
  geo::Polygon& out = scratch[static_cast<std::size_t>(slot)];
  out.outer().assign(p.begin(), p.end());
  bg::correct(out);
  return out;
}

using EdgeOf = bg::model::referring_segment<const Point2>;

// Calls f(from, to) for each edge of a polygon's outer (open) ring, in the
// ring's order and direction, as Boost's segment iteration.
template <typename F>
void forEachEdge(const geo::Polygon& polygon, F&& f) {
  const auto& ring = polygon.outer();
  for (std::size_t i = 0, j = ring.size() - 1; i < ring.size(); j = i++) f(ring[j], ring[i]);
}

// Whether two polygons (>= 3 vertices each) share a point: a vertex of one
// covered by the other (containment or overlap), or two edges that cross.
bool polygonsMeet(const geo::Polygon& a, const geo::Polygon& b) {
  geo::Box ea, eb;
  bg::envelope(a, ea);
  bg::envelope(b, eb);
  if (bg::disjoint(ea, eb)) return false;
  for (const Point2& p : a.outer()) {
    if (bg::covered_by(p, b)) return true;
  }
  for (const Point2& p : b.outer()) {
    if (bg::covered_by(p, a)) return true;
  }
  bool crossing = false;
  forEachEdge(a, [&](const Point2& a0, const Point2& a1) {
    if (crossing) return;
    geo::Box edge_box;
    bg::envelope(EdgeOf(a0, a1), edge_box);
    if (bg::disjoint(edge_box, eb)) return;
    forEachEdge(b, [&](const Point2& b0, const Point2& b1) {
      crossing = crossing || bg::intersects(EdgeOf(a0, a1), EdgeOf(b0, b1));
    });
  });
  return crossing;
}

// The least squared distance from a vertex of `from` to an edge of `to`:
// Boost's comparable point-segment distance, whose square root is its
// distance (the same projection), so one root serves the whole search.
double vertexToEdgeSquaredDistance(const geo::Polygon& from, const geo::Polygon& to) {
  double best = std::numeric_limits<double>::infinity();
  for (const Point2& p : from.outer()) {
    forEachEdge(to, [&](const Point2& t0, const Point2& t1) {
      best = std::min(best, bg::comparable_distance(p, EdgeOf(t0, t1)));
    });
  }
  return best;
}

}  // namespace

double pointPolygonDistance(const Point2& p, const Polygon2& polygon) {
  if (polygon.empty()) return std::numeric_limits<double>::infinity();
  if (polygon.size() < 3) {
    geo::Linestring l(polygon.begin(), polygon.end());
    if (l.size() == 1) return bg::distance(p, l.front());
    return bg::distance(p, l);
  }
  return bg::distance(p, scratchPolygon(polygon, 0));
}

// bg::distance of two polygons, computed the same way (0 where they meet,
// else the least vertex-to-edge distance with the same point-segment
// strategy, so the same value) but without the R-tree of edges and the
// sections it builds on every call: for hulls of a few dozen vertices the
// direct loops are faster and allocate nothing.
double polygonDistance(const Polygon2& a, const Polygon2& b) {
  if (a.empty() || b.empty()) return std::numeric_limits<double>::infinity();
  if (a.size() >= 3 && b.size() >= 3) {
    const geo::Polygon& pa = scratchPolygon(a, 0);
    const geo::Polygon& pb = scratchPolygon(b, 1);
    if (polygonsMeet(pa, pb)) return 0.0;
    return std::sqrt(std::min(vertexToEdgeSquaredDistance(pa, pb), vertexToEdgeSquaredDistance(pb, pa)));
  }
  // Degenerate: fall back to vertex-to-shape distances.
  double best = std::numeric_limits<double>::infinity();
  for (const Point2& p : a) best = std::min(best, pointPolygonDistance(p, b));
  for (const Point2& p : b) best = std::min(best, pointPolygonDistance(p, a));
  return best;
}

}  // namespace semmap
