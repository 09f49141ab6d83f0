// 2D geometry on known shapes: hulls, minimum-area rectangles, areas, IoU,
// Hausdorff and polygon distances.
#include <gtest/gtest.h>

#include <boost/geometry.hpp>
#include <boost/geometry/geometries/point_xy.hpp>
#include <boost/geometry/geometries/polygon.hpp>

#include <algorithm>
#include <cmath>
#include <random>

#include "semmap/core/geometry2d.h"

namespace semmap {
namespace {

constexpr double kPi = 3.14159265358979323846;

Polygon2 square(double x0, double y0, double side) {
  return {{x0, y0}, {x0 + side, y0}, {x0 + side, y0 + side}, {x0, y0 + side}};
}

double signedArea(const Polygon2& p) {
  double a = 0.0;
  for (std::size_t i = 0; i < p.size(); ++i) {
    const Point2& q = p[i];
    const Point2& r = p[(i + 1) % p.size()];
    a += q.x * r.y - r.x * q.y;
  }
  return 0.5 * a;
}

// Difference of two undirected axis angles, in [0, pi/2].
double axisAngleError(double a, double b) { return std::abs(std::remainder(a - b, kPi)); }

// Points filling a length x width rectangle (grid including its boundary).
std::vector<Point2> rectanglePoints(const Point2& center, double length, double width, double yaw) {
  std::vector<Point2> out;
  const double c = std::cos(yaw), s = std::sin(yaw);
  constexpr int kSteps = 20;
  for (int i = 0; i <= kSteps; ++i) {
    for (int j = 0; j <= kSteps; ++j) {
      const double l = (static_cast<double>(i) / kSteps - 0.5) * length;
      const double w = (static_cast<double>(j) / kSteps - 0.5) * width;
      out.push_back({center.x + c * l - s * w, center.y + s * l + c * w});
    }
  }
  return out;
}

TEST(ConvexHull, KeepsOnlyTheCornersOfASquareCounterClockwise) {
  const std::vector<Point2> points = {{0, 0}, {1, 0}, {1, 1}, {0, 1}, {0.5, 0.5}, {0.2, 0.7}, {0.5, 0}, {1, 0.3}};
  const Polygon2 hull = convexHull(points);
  ASSERT_EQ(hull.size(), 4u);
  for (const Point2& corner : square(0, 0, 1)) {
    EXPECT_NE(std::find(hull.begin(), hull.end(), corner), hull.end()) << corner.x << ", " << corner.y;
  }
  EXPECT_GT(signedArea(hull), 0.0) << "counter-clockwise";
  EXPECT_NE(hull.front(), hull.back()) << "open ring";
}

TEST(ConvexHull, CollinearPointsGiveADegenerateHull) {
  const Polygon2 hull = convexHull({{0, 0}, {1, 1}, {2, 2}, {3, 3}});
  EXPECT_LE(hull.size(), 2u);
  EXPECT_EQ(polygonArea(hull), 0.0);
}

TEST(ConvexHull, EmptyInputGivesEmptyHull) { EXPECT_TRUE(convexHull({}).empty()); }

// Large inputs are first thinned to the points outside the octagon of their
// extremes: points strictly inside a hull never change it. So the hull of a
// few boundary points (too few to be thinned) equals the hull of the same
// points among thousands inside, in any order: same vertices, same order.
// Boundary points include collinear ones on the edges and duplicates, a
// lattice (many points exactly on the octagon's edges) and far coordinates.
TEST(ConvexHull, ThousandsOfInteriorPointsDoNotChangeTheHull) {
  std::mt19937 rng(17);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  for (int trial = 0; trial < 40; ++trial) {
    const Point2 origin{trial % 4 == 3 ? 1e5 : 10.0 * unit(rng), trial % 4 == 3 ? -2e5 : 10.0 * unit(rng)};
    std::vector<Point2> corners;
    const int n = 3 + trial % 9;
    for (int i = 0; i < n; ++i) {  // a convex polygon: points on an ellipse
      const double a = 2.0 * kPi * (i + 0.3 * unit(rng)) / n;
      corners.push_back({origin.x + 1.5 * std::cos(a), origin.y + 0.7 * std::sin(a)});
    }
    std::vector<Point2> boundary = corners;
    for (int i = 0; i < 6; ++i) {  // on edges, and a repeated corner
      const Point2& a = corners[static_cast<std::size_t>(i % n)];
      const Point2& b = corners[static_cast<std::size_t>((i + 1) % n)];
      boundary.push_back({a.x + 0.5 * (b.x - a.x), a.y + 0.5 * (b.y - a.y)});
    }
    boundary.push_back(corners.front());
    ASSERT_LT(boundary.size(), 32u) << "few enough not to be thinned";
    std::vector<Point2> many = boundary;
    std::uniform_int_distribution<std::size_t> pick(0, corners.size() - 1);
    for (int i = 0; i < 3000; ++i) {  // convex combinations drawn 2 % towards the centre: strictly inside
      const Point2 &a = corners[pick(rng)], &b = corners[pick(rng)], &c = corners[pick(rng)];
      double u = unit(rng), v = unit(rng);
      if (u + v > 1.0) {
        u = 1.0 - u;
        v = 1.0 - v;
      }
      const double x = u * (b.x - a.x) + v * (c.x - a.x) + (a.x - origin.x);
      const double y = u * (b.y - a.y) + v * (c.y - a.y) + (a.y - origin.y);
      many.push_back({origin.x + 0.98 * x, origin.y + 0.98 * y});
    }
    std::shuffle(many.begin(), many.end(), rng);
    EXPECT_EQ(convexHull(many), convexHull(boundary)) << "trial " << trial;
  }
  // A filled lattice: its rows and columns lie on the octagon's edges.
  std::vector<Point2> lattice;
  for (int i = 0; i <= 40; ++i) {
    for (int j = 0; j <= 30; ++j) {
      lattice.push_back({0.02 * i, 0.02 * j});
    }
  }
  const Polygon2 hull = convexHull(lattice);
  EXPECT_EQ(hull.size(), 4u);
  EXPECT_NEAR(polygonArea(hull), 0.8 * 0.6, 1e-12);
}

TEST(MinAreaRectangle, RecoversARotatedRectangle) {
  const Point2 center{1.5, -0.5};
  const double yaw = 30.0 * kPi / 180.0;
  const OrientedBox2 box = minAreaRectangle(convexHull(rectanglePoints(center, 0.8, 0.3, yaw)));
  EXPECT_NEAR(box.length_m, 0.8, 1e-9);
  EXPECT_NEAR(box.width_m, 0.3, 1e-9);
  EXPECT_NEAR(axisAngleError(box.yaw_rad, yaw), 0.0, 1e-9);
  EXPECT_NEAR(box.center.x, center.x, 1e-9);
  EXPECT_NEAR(box.center.y, center.y, 1e-9);
  EXPECT_NEAR(box.area(), 0.24, 1e-9);
}

TEST(MinAreaRectangle, YawIsNormalisedToHalfOpenRangeAroundZero) {
  const double yaw = 120.0 * kPi / 180.0;  // the same axis as -60 degrees
  const OrientedBox2 box = minAreaRectangle(convexHull(rectanglePoints({0, 0}, 1.0, 0.4, yaw)));
  EXPECT_NEAR(box.length_m, 1.0, 1e-9);
  EXPECT_NEAR(box.width_m, 0.4, 1e-9);
  EXPECT_NEAR(box.yaw_rad, -60.0 * kPi / 180.0, 1e-9);
  EXPECT_GE(box.yaw_rad, -kPi / 2);
  EXPECT_LT(box.yaw_rad, kPi / 2);
}

TEST(MinAreaRectangle, LengthIsTheLongerSideEvenWhenTheFirstEdgeIsShort) {
  // Hull starts along the short side (0.2 along x, 0.9 along y).
  const OrientedBox2 box = minAreaRectangle({{0, 0}, {0.2, 0}, {0.2, 0.9}, {0, 0.9}});
  EXPECT_NEAR(box.length_m, 0.9, 1e-12);
  EXPECT_NEAR(box.width_m, 0.2, 1e-12);
  EXPECT_NEAR(axisAngleError(box.yaw_rad, kPi / 2), 0.0, 1e-12);
}

TEST(MinAreaRectangle, OfATriangleHasTheMinimalArea) {
  // Right triangle with legs 3 and 4: the optimum lies on a side; a leg gives 12.
  const OrientedBox2 box = minAreaRectangle({{0, 0}, {3, 0}, {0, 4}});
  EXPECT_NEAR(box.area(), 12.0, 1e-9);
}

TEST(OrientedBox2, CornersAreCounterClockwiseAroundTheCentre) {
  const OrientedBox2 box{{1, 1}, 2.0, 1.0, kPi / 2};
  const Polygon2 p = box.polygon();
  ASSERT_EQ(p.size(), 4u);
  EXPECT_NEAR(signedArea(p), 2.0, 1e-12);
  const Point2 c = polygonCentroid(p);
  EXPECT_NEAR(c.x, 1.0, 1e-12);
  EXPECT_NEAR(c.y, 1.0, 1e-12);
  // Length along map y after a quarter turn.
  double y_min = 1e9, y_max = -1e9;
  for (const Point2& q : p) {
    y_min = std::min(y_min, q.y);
    y_max = std::max(y_max, q.y);
  }
  EXPECT_NEAR(y_max - y_min, 2.0, 1e-12);
}

TEST(PolygonArea, AreaAndCentroidOfKnownShapes) {
  EXPECT_NEAR(polygonArea(square(0, 0, 2)), 4.0, 1e-12);
  EXPECT_NEAR(polygonArea({{0, 0}, {4, 0}, {0, 3}}), 6.0, 1e-12);
  const Point2 c = polygonCentroid({{0, 0}, {3, 0}, {0, 3}});
  EXPECT_NEAR(c.x, 1.0, 1e-12);
  EXPECT_NEAR(c.y, 1.0, 1e-12);
  const Point2 segment_mean = polygonCentroid({{0, 0}, {2, 0}});
  EXPECT_NEAR(segment_mean.x, 1.0, 1e-12);
  EXPECT_NEAR(segment_mean.y, 0.0, 1e-12);
}

TEST(IntersectionOverUnion, OfKnownSquares) {
  EXPECT_NEAR(intersectionOverUnion(square(0, 0, 2), square(0, 0, 2)), 1.0, 1e-12);
  // Overlap 1x2 = 2, union 4 + 4 - 2 = 6.
  EXPECT_NEAR(intersectionArea(square(0, 0, 2), square(1, 0, 2)), 2.0, 1e-12);
  EXPECT_NEAR(intersectionOverUnion(square(0, 0, 2), square(1, 0, 2)), 1.0 / 3.0, 1e-12);
  // A unit square inside a 2x2 one: 1 / 4.
  EXPECT_NEAR(intersectionOverUnion(square(0.5, 0.5, 1), square(0, 0, 2)), 0.25, 1e-12);
  EXPECT_EQ(intersectionOverUnion(square(0, 0, 1), square(5, 5, 1)), 0.0);
}

TEST(PolygonsIntersect, TouchingOverlappingAndDisjoint) {
  EXPECT_TRUE(polygonsIntersect(square(0, 0, 1), square(0.5, 0.5, 1)));
  EXPECT_TRUE(polygonsIntersect(square(0, 0, 1), square(1, 0, 1))) << "a shared edge counts";
  EXPECT_TRUE(polygonsIntersect(square(0, 0, 3), square(1, 1, 1))) << "containment counts";
  EXPECT_FALSE(polygonsIntersect(square(0, 0, 1), square(1.1, 0, 1)));
}

TEST(HausdorffDistance, OfTwoOffsetSquares) {
  EXPECT_NEAR(hausdorffDistance(square(0, 0, 1), square(0.3, 0, 1)), 0.3, 1e-9);
  // Offset (0.3, 0.4): the farthest boundary point is a corner, 0.5 away.
  EXPECT_NEAR(hausdorffDistance(square(0, 0, 1), square(0.3, 0.4, 1)), 0.5, 1e-9);
  EXPECT_NEAR(hausdorffDistance(square(0, 0, 1), square(0, 0, 1)), 0.0, 1e-12);
}

TEST(HausdorffDistance, IsSymmetricForNestedSquares) {
  // Inner square 1x1 centred in a 3x3: every outer boundary point is >= 1
  // from the inner boundary; the outer corners are sqrt(2) away.
  const Polygon2 outer = square(0, 0, 3), inner = square(1, 1, 1);
  EXPECT_NEAR(hausdorffDistance(outer, inner), std::sqrt(2.0), 1e-9);
  EXPECT_NEAR(hausdorffDistance(inner, outer), std::sqrt(2.0), 1e-9);
}

TEST(PolygonDistance, GapOverlapAndContainment) {
  EXPECT_NEAR(polygonDistance(square(0, 0, 1), square(3, 0, 1)), 2.0, 1e-12);
  EXPECT_NEAR(polygonDistance(square(0, 0, 1), square(4, 5, 1)), 5.0, 1e-12);  // corner to corner: (3, 4)
  EXPECT_EQ(polygonDistance(square(0, 0, 1), square(0.5, 0.5, 1)), 0.0);
  EXPECT_EQ(polygonDistance(square(0, 0, 3), square(1, 1, 1)), 0.0);
}

// Random shapes of a few dozen vertices at random offsets: apart, touching
// by chance, overlapping, one inside the other; convex (as footprints are)
// and star-shaped (not convex).
struct RandomShapes {
  std::mt19937 rng{11};
  std::uniform_real_distribution<double> unit{0.0, 1.0};

  Polygon2 hull() {
    std::vector<Point2> points(3 + rng() % 40);
    const double cx = 3.0 * unit(rng), cy = 3.0 * unit(rng), r = 0.05 + unit(rng);
    for (Point2& p : points) p = {cx + r * (2 * unit(rng) - 1), cy + r * (2 * unit(rng) - 1)};
    return convexHull(points);
  }
  Polygon2 star() {
    const std::size_t n = 5 + rng() % 20;
    const double cx = 3.0 * unit(rng), cy = 3.0 * unit(rng), r = 0.05 + unit(rng);
    Polygon2 p;
    for (std::size_t i = 0; i < n; ++i) {
      const double angle = 2.0 * kPi * static_cast<double>(i) / static_cast<double>(n);
      const double radius = r * (i % 2 ? 0.3 + 0.7 * unit(rng) : 1.0);
      p.push_back({cx + radius * std::cos(angle), cy + radius * std::sin(angle)});
    }
    return p;
  }
};

// What Boost.Geometry's own polygon-to-polygon and point-to-polygon
// distances give, on its own polygon type (counter-clockwise and open, as
// Polygon2: the rounding of a point-segment distance depends on the edge's
// direction).
namespace bgm = boost::geometry::model;
using BoostPolygon = bgm::polygon<bgm::d2::point_xy<double>, /*ClockWise=*/false, /*Closed=*/false>;

BoostPolygon boostPolygon(const Polygon2& p) {
  BoostPolygon out;
  for (const Point2& q : p) out.outer().push_back({q.x, q.y});
  boost::geometry::correct(out);
  return out;
}

TEST(PolygonDistance, IsBoostGeometrysDistanceOnRandomShapes) {
  RandomShapes shapes;
  int apart = 0, meeting = 0;
  for (int i = 0; i < 4000; ++i) {
    Polygon2 a = i % 3 == 0 ? shapes.star() : shapes.hull();
    const Polygon2 b = i % 5 == 0 ? shapes.star() : shapes.hull();
    if (i % 7 == 0) std::reverse(a.begin(), a.end());  // clockwise: corrected first
    const double expected = boost::geometry::distance(boostPolygon(a), boostPolygon(b));
    ASSERT_EQ(polygonDistance(a, b), expected) << "pair " << i;
    ASSERT_EQ(polygonDistance(b, a), expected) << "pair " << i;
    (expected == 0.0 ? meeting : apart)++;
  }
  EXPECT_GT(apart, 500);
  EXPECT_GT(meeting, 500);
}

TEST(PolygonDistance, CrossingShapesWithNoVertexInsideTheOtherMeet) {
  const Polygon2 wide = {{0, 1}, {3, 1}, {3, 2}, {0, 2}}, tall = {{1, 0}, {2, 0}, {2, 3}, {1, 3}};
  EXPECT_EQ(polygonDistance(wide, tall), 0.0);
  EXPECT_EQ(polygonDistance(tall, wide), 0.0);
}

TEST(PointPolygonDistance, IsBoostGeometrysDistanceOnRandomShapes) {
  RandomShapes shapes;
  for (int i = 0; i < 2000; ++i) {
    Polygon2 polygon = i % 2 ? shapes.star() : shapes.hull();
    if (i % 7 == 0) std::reverse(polygon.begin(), polygon.end());
    const Point2 p{3.0 * shapes.unit(shapes.rng), 3.0 * shapes.unit(shapes.rng)};
    const double expected =
        boost::geometry::distance(bgm::d2::point_xy<double>(p.x, p.y), boostPolygon(polygon));
    ASSERT_EQ(pointPolygonDistance(p, polygon), expected) << "case " << i;
  }
}

TEST(PointPolygonDistance, OutsideOnAndInside) {
  const Polygon2 unit = square(0, 0, 1);
  EXPECT_NEAR(pointPolygonDistance({2, 0.5}, unit), 1.0, 1e-12);
  EXPECT_NEAR(pointPolygonDistance({2, 2}, unit), std::sqrt(2.0), 1e-12);
  EXPECT_EQ(pointPolygonDistance({1, 0.5}, unit), 0.0);
  EXPECT_EQ(pointPolygonDistance({0.5, 0.5}, unit), 0.0);
}

TEST(PolygonContains, InsideBoundaryAndOutside) {
  const Polygon2 triangle = {{0, 0}, {2, 0}, {0, 2}};
  EXPECT_TRUE(polygonContains(triangle, {0.5, 0.5}));
  EXPECT_TRUE(polygonContains(triangle, {1, 1})) << "on the hypotenuse";
  EXPECT_TRUE(polygonContains(triangle, {0, 0})) << "a vertex";
  EXPECT_FALSE(polygonContains(triangle, {1.1, 1.1}));
  EXPECT_FALSE(polygonContains({{0, 0}, {1, 1}}, {0.5, 0.5})) << "a segment contains nothing";
}

}  // namespace
}  // namespace semmap
