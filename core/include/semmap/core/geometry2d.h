// 2D geometry on the map's xy plane, built on Boost.Geometry: convex hull,
// minimum-area oriented rectangle (rotating calipers), areas, intersection
// over union, Hausdorff and polygon distances. Pure functions, thread-safe.
// Polygons are Polygon2 (counter-clockwise, not closed); units are metres.
#pragma once

#include <array>
#include <vector>

#include "semmap/core/types.h"

namespace semmap {

// Oriented rectangle: centre, full side lengths, and yaw of the length axis
// (radians, counter-clockwise from map x). length_m >= width_m.
struct OrientedBox2 {
  Point2 center;
  double length_m = 0.0;
  double width_m = 0.0;
  double yaw_rad = 0.0;

  std::array<Point2, 4> corners() const;  // counter-clockwise
  Polygon2 polygon() const;
  double area() const { return length_m * width_m; }
};

// Convex hull (counter-clockwise, not closed) of any set of points. Fewer than
// three distinct, non-collinear points give a degenerate hull (<= 2 vertices).
Polygon2 convexHull(const std::vector<Point2>& points);

// Minimum-area enclosing rectangle of a convex polygon by rotating calipers
// (Freeman & Shapira 1975: one side of the optimum lies on a hull edge).
OrientedBox2 minAreaRectangle(const Polygon2& convex_hull);

double polygonArea(const Polygon2& polygon);
// No two edges cross or touch but at their shared vertex (a pentagram and a
// bow tie are not simple). Either orientation.
bool polygonIsSimple(const Polygon2& polygon);
// Area centroid; the vertex mean for degenerate polygons.
Point2 polygonCentroid(const Polygon2& polygon);
double intersectionArea(const Polygon2& a, const Polygon2& b);
double intersectionOverUnion(const Polygon2& a, const Polygon2& b);
bool polygonsIntersect(const Polygon2& a, const Polygon2& b);
bool polygonContains(const Polygon2& polygon, const Point2& p);  // boundary counts as inside
bool polygonCoveredBy(const Polygon2& inner, const Polygon2& outer);  // no point of inner outside outer
// Symmetric Hausdorff distance between the two boundaries, evaluated on the
// boundaries densified to max_segment_m.
double hausdorffDistance(const Polygon2& a, const Polygon2& b, double max_segment_m = 0.005);
// 0 when they intersect or one contains the other.
double polygonDistance(const Polygon2& a, const Polygon2& b);
double pointPolygonDistance(const Point2& p, const Polygon2& polygon);

}  // namespace semmap
