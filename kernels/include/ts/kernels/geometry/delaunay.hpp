// Delaunay triangulation of integer points (the ELAS support points: pixel coordinates).
//
// Incremental insertion with Lawson edge flips, point location by a visibility walk from the last
// triangle. Predicates are exact: orientation in 64-bit and in-circle in 64/128-bit integer
// arithmetic, so the result is a true Delaunay triangulation for any input (duplicates are
// skipped, the one with the lowest index kept; collinear and cocircular sets are handled).
// Cocircular ties are broken by simulation of simplicity (Edelsbrunner and Muecke 1990): each
// point's lift x^2 + y^2 is raised by an infinitesimal that is larger the lower its index, so the
// triangulation is unique and does not depend on the order of insertion. Points are inserted along
// a Hilbert curve (fewer flips than in input order: lattice rows in input order flip about 11
// edges per point), or in input order if asked. Points are enclosed in a super-triangle with vertices 2^24 away;
// triangles that touch it are dropped, so for points far inside that bound the output is the triangulation of their
// convex hull (a hull edge can only be missed if three hull points are collinear to within about 2^-12 of a pixel,
// which integer points of an image cannot be). Memory: reserve(n) allocates for n points once; triangulate() then never
// allocates for <= n points. Never throws from triangulate() and never exits: coordinates outside [-2^20, 2^20] are
// skipped and counted.
#pragma once

#include <array>
#include <cstdint>
#include <span>
#include <vector>

namespace ts::kernels {

struct IPoint {
  std::int32_t x = 0;
  std::int32_t y = 0;
};

/// Triangle as indices into the input points, counter-clockwise (in x-right, y-down image
/// coordinates this is clockwise on screen; the orientation test is the mathematical one).
using TriangleIdx = std::array<std::int32_t, 3>;

class Delaunay {
 public:
  enum class Order : std::uint8_t { hilbert, input };
  /// Preallocates for up to `max_points` points.
  void reserve(std::size_t max_points);
  /// Triangulates `points`; the result stays valid until the next call. Returns the triangles.
  /// The triangle set is the same for either insertion order; the order of the list is not.
  std::span<const TriangleIdx> triangulate(std::span<const IPoint> points, Order order = Order::hilbert);
  /// Points skipped by the last call (duplicates or out of range).
  [[nodiscard]] std::size_t skipped() const noexcept { return skipped_; }

 private:
  struct Tri {
    std::array<std::int32_t, 3> v;  ///< vertex ids (point index, or super vertices n..n+2)
    /// Across the edge opposite v[i]: the neighbour's edge there, as triangle * 4 + its edge
    /// index (the two triangles' references point at each other); -1 = none.
    std::array<std::int32_t, 3> n;
  };
  [[nodiscard]] IPoint vertex(std::int32_t id) const noexcept { return verts_[static_cast<std::size_t>(id)]; }
  [[nodiscard]] std::int32_t locate(const IPoint& p, int* on_edge) noexcept;
  void insert(std::int32_t id);
  void legalize(std::int32_t t);
  /// Points the edge reference `ref` (if any) at `to`.
  void link(std::int32_t ref, std::int32_t to) noexcept;

  std::vector<IPoint> verts_;  ///< the input points, then the super-triangle's three
  std::vector<Tri> tris_;
  std::vector<std::int32_t> stack_;
  std::vector<TriangleIdx> out_;
  std::vector<std::uint64_t> keys_, keys_tmp_;  ///< insertion order: Hilbert key << 32 | index
  std::int32_t last_ = 0;
  std::size_t skipped_ = 0;
};

/// Exact predicates (exposed for tests). orient2d > 0 when a, b, c turn counter-clockwise;
/// incircle > 0 when d lies inside the circumcircle of the counter-clockwise triangle a, b, c.
[[nodiscard]] std::int64_t orient2d(const IPoint& a, const IPoint& b, const IPoint& c) noexcept;
[[nodiscard]] int incircle_sign(const IPoint& a, const IPoint& b, const IPoint& c, const IPoint& d) noexcept;
/// incircle_sign with ties broken by simulation of simplicity: ids[i] is the priority of point i
/// (lower = larger lift perturbation); 0 only when all four points are collinear.
[[nodiscard]] int incircle_sos(const std::array<IPoint, 4>& p, const std::array<std::int32_t, 4>& ids) noexcept;

}  // namespace ts::kernels
