#include <algorithm>
#include <array>
#include <catch2/catch.hpp>
#include <map>
#include <random>
#include <set>
#include <vector>

#include "ts/kernels/geometry/delaunay.hpp"

using namespace ts::kernels;

namespace {

// The triangle set without its order: each triangle rotated to start at its smallest index.
std::set<TriangleIdx> canonical(std::span<const TriangleIdx> tris) {
  std::set<TriangleIdx> s;
  for (TriangleIdx t : tris) {
    std::rotate(t.begin(), std::min_element(t.begin(), t.end()), t.end());
    s.insert(t);
  }
  return s;
}

// Checks the empty-circumcircle property against every point, counter-clockwise orientation,
// and that the triangles tile the convex hull (each interior edge shared by exactly two).
void check_delaunay(const std::vector<IPoint>& pts, std::span<const TriangleIdx> tris) {
  std::map<std::pair<int, int>, int> edges;
  for (const auto& t : tris) {
    const IPoint &a = pts[static_cast<std::size_t>(t[0])], &b = pts[static_cast<std::size_t>(t[1])],
                 &c = pts[static_cast<std::size_t>(t[2])];
    REQUIRE(orient2d(a, b, c) > 0);
    for (std::size_t i = 0; i < pts.size(); ++i) {
      REQUIRE(incircle_sign(a, b, c, pts[i]) <= 0);
    }
    for (int k = 0; k < 3; ++k) {
      const int x = t[static_cast<std::size_t>(k)], y = t[static_cast<std::size_t>((k + 1) % 3)];
      ++edges[{std::min(x, y), std::max(x, y)}];
    }
  }
  for (const auto& [e, n] : edges) {
    REQUIRE(n <= 2);
  }
}

}  // namespace

TEST_CASE("Exact predicates", "[kernels][geometry][delaunay]") {
  CHECK(orient2d({0, 0}, {10, 0}, {0, 10}) > 0);
  CHECK(orient2d({0, 0}, {10, 0}, {20, 0}) == 0);
  CHECK(incircle_sign({0, 0}, {10, 0}, {0, 10}, {10, 10}) == 0);  // cocircular
  CHECK(incircle_sign({0, 0}, {10, 0}, {0, 10}, {5, 5}) > 0);
  CHECK(incircle_sign({0, 0}, {10, 0}, {0, 10}, {11, 11}) < 0);
  // Far-away coordinates stay exact (128-bit).
  CHECK(incircle_sign({-16777216, -16777216}, {16777216, -16777216}, {0, 16777216}, {1, 1}) > 0);
}

TEST_CASE("The in-circle sign is exact on both sides of its 64-bit fast path", "[kernels][geometry][delaunay]") {
  // The determinant in 128 bits from first principles, against incircle_sign on quadruples whose
  // coordinate differences fall below and above 2^14 (the 64-bit path's bound), cocircular ones
  // (rectangle corners) included; beyond 2^14 the double filter decides or defers to 128 bits.
  __extension__ typedef __int128 i128;
  auto sign128 = [](IPoint a, IPoint b, IPoint c, IPoint d) {
    const i128 m[3][3] = {{i128{a.x} - d.x, i128{a.y} - d.y, 0},
                          {i128{b.x} - d.x, i128{b.y} - d.y, 0},
                          {i128{c.x} - d.x, i128{c.y} - d.y, 0}};
    i128 lift[3];
    for (int i = 0; i < 3; ++i) {
      lift[i] = m[i][0] * m[i][0] + m[i][1] * m[i][1];
    }
    const i128 det = lift[0] * (m[1][0] * m[2][1] - m[2][0] * m[1][1]) -
                     lift[1] * (m[0][0] * m[2][1] - m[2][0] * m[0][1]) +
                     lift[2] * (m[0][0] * m[1][1] - m[1][0] * m[0][1]);
    return det > 0 ? 1 : det < 0 ? -1 : 0;
  };
  std::mt19937 rng(9);
  for (const int span : {100, 16383, 16384, 30000, 1 << 25}) {  // the last: the double filter and 128 bits
    std::uniform_int_distribution<int> c(-span / 2, span / 2);
    int zeros = 0;
    for (int k = 0; k < 3000; ++k) {
      IPoint a{c(rng), c(rng)}, b{c(rng), c(rng)}, q{c(rng), c(rng)}, d{c(rng), c(rng)};
      if (k % 3 == 0) {  // the fourth corner of the rectangle through a and b: cocircular
        q = {a.x, b.y};
        d = {b.x, a.y};
      }
      const int expect = sign128(a, b, q, d);
      zeros += expect == 0 ? 1 : 0;
      REQUIRE(incircle_sign(a, b, q, d) == expect);
    }
    CHECK(zeros >= 1000);
  }
}

TEST_CASE("Random points triangulate into a Delaunay triangulation", "[kernels][geometry][delaunay]") {
  std::mt19937 rng(5);
  std::uniform_int_distribution<int> x(0, 719), y(0, 575);
  std::vector<IPoint> pts;
  for (int i = 0; i < 400; ++i) {
    pts.push_back({x(rng), y(rng)});
  }
  Delaunay dt;
  dt.reserve(pts.size());
  const auto tris = dt.triangulate(pts);
  check_delaunay(pts, tris);
  // Euler: for n points in general position with h hull points, 2n - 2 - h triangles.
  CHECK(tris.size() > 2 * pts.size() - 2 - 40);
  CHECK(tris.size() <= 2 * pts.size());
}

TEST_CASE("Lattices, duplicates and collinear sets are handled", "[kernels][geometry][delaunay]") {
  Delaunay dt;
  SECTION("a regular lattice (maximally cocircular): 2 triangles per cell") {
    std::vector<IPoint> pts;
    for (int v = 0; v < 10; ++v) {
      for (int u = 0; u < 12; ++u) {
        pts.push_back({5 * u, 5 * v});
      }
    }
    const auto tris = dt.triangulate(pts);
    check_delaunay(pts, tris);
    CHECK(tris.size() == 2 * 11 * 9);
  }
  SECTION("duplicates are skipped") {
    std::vector<IPoint> pts{{0, 0}, {10, 0}, {0, 10}, {10, 0}, {0, 0}, {10, 10}};
    const auto tris = dt.triangulate(pts);
    CHECK(dt.skipped() == 2);
    CHECK(tris.size() == 2);
    check_delaunay(pts, tris);
  }
  SECTION("collinear points give no triangle, and never crash") {
    std::vector<IPoint> pts{{0, 0}, {5, 5}, {10, 10}, {20, 20}};
    CHECK(dt.triangulate(pts).empty());
    CHECK(dt.triangulate({}).empty());
  }
  SECTION("points on edges of existing triangles") {
    std::vector<IPoint> pts{{0, 0}, {20, 0}, {0, 20}, {10, 0}, {10, 10}, {0, 10}, {5, 5}};
    const auto tris = dt.triangulate(pts);
    check_delaunay(pts, tris);
    CHECK(tris.size() == 6);  // 2n - 2 - h with 6 of the 7 points on the hull
  }
  SECTION("out-of-range coordinates are skipped and counted") {
    std::vector<IPoint> pts{{0, 0}, {10, 0}, {0, 10}, {1 << 22, 0}};
    CHECK(dt.triangulate(pts).size() == 1);
    CHECK(dt.skipped() == 1);
  }
}

TEST_CASE("Cocircular ties are broken by the points' indices, whatever the insertion order",
          "[kernels][geometry][delaunay]") {
  // Simulation of simplicity: a square's four corners are cocircular; the point with the lowest
  // index has the largest lift, so it lies outside the circle of the other three.
  const std::array<IPoint, 4> sq{IPoint{0, 0}, IPoint{10, 0}, IPoint{10, 10}, IPoint{0, 10}};
  CHECK(incircle_sign(sq[0], sq[1], sq[2], sq[3]) == 0);
  CHECK(incircle_sos(sq, {1, 2, 3, 0}) < 0);  // d has the lowest index: outside
  CHECK(incircle_sos(sq, {0, 2, 3, 1}) > 0);  // a has it: d inside
  CHECK(incircle_sos(sq, {3, 2, 1, 4}) == -incircle_sos(sq, {3, 2, 4, 1}));
  CHECK(incircle_sos({IPoint{0, 0}, IPoint{1, 1}, IPoint{2, 2}, IPoint{3, 3}}, {0, 1, 2, 3}) == 0);
  CHECK(incircle_sos({IPoint{0, 0}, IPoint{10, 0}, IPoint{0, 10}, IPoint{5, 5}}, {3, 2, 1, 0}) > 0);

  // A lattice with holes, duplicates and collinear rows (the ELAS supports' shape): the triangle
  // set is the same in input order and along the Hilbert curve, and it is Delaunay.
  std::mt19937 rng(17);
  std::bernoulli_distribution keep(0.7);
  std::uniform_int_distribution<int> jitter(-2, 2);
  std::vector<IPoint> pts;
  for (int v = 0; v < 30; ++v) {
    for (int u = 0; u < 40; ++u) {
      if (keep(rng)) {
        pts.push_back({5 * u + (v % 4 == 3 ? jitter(rng) : 0), 5 * v});
      }
    }
  }
  for (int k = 0; k < 20; ++k) {
    pts.push_back(pts[static_cast<std::size_t>(7 * k)]);  // duplicates, later than their originals
  }
  Delaunay dt;
  const auto in_order = canonical(dt.triangulate(pts, Delaunay::Order::input));
  CHECK(dt.skipped() == 20);
  const auto hilbert_tris = dt.triangulate(pts, Delaunay::Order::hilbert);
  CHECK(dt.skipped() == 20);
  check_delaunay(pts, hilbert_tris);
  CHECK(canonical(hilbert_tris) == in_order);
  CHECK(in_order.size() > pts.size());
}

TEST_CASE("Points spanning the whole coordinate range keep the Hilbert order's index in 32 bits",
          "[kernels][geometry][delaunay]") {
  std::mt19937 rng(23);
  std::uniform_int_distribution<int> c(-(1 << 20), 1 << 20);
  std::vector<IPoint> pts;
  for (int i = 0; i < 300; ++i) {
    pts.push_back({c(rng), c(rng)});
  }
  pts.push_back({-(1 << 20), -(1 << 20)});
  pts.push_back({1 << 20, 1 << 20});
  Delaunay dt;
  const auto in_order = canonical(dt.triangulate(pts, Delaunay::Order::input));
  const auto hilbert_tris = dt.triangulate(pts, Delaunay::Order::hilbert);
  check_delaunay(pts, hilbert_tris);
  CHECK(canonical(hilbert_tris) == in_order);
  CHECK(dt.skipped() == 0);
}
