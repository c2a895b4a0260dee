#include "ts/kernels/geometry/delaunay.hpp"

#include <algorithm>
#include <bit>
#include <cmath>

namespace ts::kernels {
namespace {
constexpr std::int32_t kSuper = 1 << 24;
constexpr std::int32_t kMaxCoord = 1 << 20;
inline int next(int i) { return i == 2 ? 0 : i + 1; }
inline int prev(int i) { return i == 0 ? 2 : i - 1; }
// An edge reference: triangle t's edge e (the edge opposite its vertex e) as t * 4 + e; -1 = none.
inline std::int32_t edge_ref(std::int32_t t, int e) { return t * 4 + e; }
inline std::int32_t tri_of(std::int32_t ref) { return ref >> 2; }
inline int edge_of(std::int32_t ref) { return ref & 3; }

}  // namespace

std::int64_t orient2d(const IPoint& a, const IPoint& b, const IPoint& c) noexcept {
  return (static_cast<std::int64_t>(b.x) - a.x) * (static_cast<std::int64_t>(c.y) - a.y) -
         (static_cast<std::int64_t>(b.y) - a.y) * (static_cast<std::int64_t>(c.x) - a.x);
}

namespace {
// The in-circle sign, inlined into the flip loop (incircle_sign is its public face).
[[gnu::always_inline]] inline int incircle_exact(const IPoint& a, const IPoint& b, const IPoint& c,
                                                 const IPoint& d) noexcept {
  // Differences below 2^14 (every image point against another): each term is below 2^58 and the
  // sum below 2^60, exact in 64 bits. Anything farther (the super-triangle) takes 128 bits.
  {
    const std::int64_t adx = static_cast<std::int64_t>(a.x) - d.x, ady = static_cast<std::int64_t>(a.y) - d.y;
    const std::int64_t bdx = static_cast<std::int64_t>(b.x) - d.x, bdy = static_cast<std::int64_t>(b.y) - d.y;
    const std::int64_t cdx = static_cast<std::int64_t>(c.x) - d.x, cdy = static_cast<std::int64_t>(c.y) - d.y;
    constexpr std::int64_t kLim = std::int64_t{1} << 14;
    auto small = [](std::int64_t v) { return v > -kLim && v < kLim; };
    if (small(adx) && small(ady) && small(bdx) && small(bdy) && small(cdx) && small(cdy)) {
      const std::int64_t det = (adx * adx + ady * ady) * (bdx * cdy - cdx * bdy) +
                               (bdx * bdx + bdy * bdy) * (cdx * ady - adx * cdy) +
                               (cdx * cdx + cdy * cdy) * (adx * bdy - bdx * ady);
      return det > 0 ? 1 : det < 0 ? -1 : 0;
    }
  }
  // Farther points (the super-triangle's): the determinant in double first, trusted when it
  // exceeds Shewchuk's static error bound for incircle (Robust Predicates, 1997: (10 + 96 eps) eps
  // times the permanent); 128-bit integers only when it does not.
  {
    const double adx = static_cast<double>(a.x) - d.x, ady = static_cast<double>(a.y) - d.y;
    const double bdx = static_cast<double>(b.x) - d.x, bdy = static_cast<double>(b.y) - d.y;
    const double cdx = static_cast<double>(c.x) - d.x, cdy = static_cast<double>(c.y) - d.y;
    const double alift = adx * adx + ady * ady, blift = bdx * bdx + bdy * bdy, clift = cdx * cdx + cdy * cdy;
    const double det =
        alift * (bdx * cdy - cdx * bdy) + blift * (cdx * ady - adx * cdy) + clift * (adx * bdy - bdx * ady);
    const double permanent = alift * (std::abs(bdx * cdy) + std::abs(cdx * bdy)) +
                             blift * (std::abs(cdx * ady) + std::abs(adx * cdy)) +
                             clift * (std::abs(adx * bdy) + std::abs(bdx * ady));
    constexpr double kEps = 1.1102230246251565e-16;  // 2^-53
    const double bound = (10.0 + 96.0 * kEps) * kEps * permanent;
    if (det > bound) {
      return 1;
    }
    if (-det > bound) {
      return -1;
    }
  }
  __extension__ typedef __int128 i128;
  const i128 adx = static_cast<i128>(a.x) - d.x, ady = static_cast<i128>(a.y) - d.y;
  const i128 bdx = static_cast<i128>(b.x) - d.x, bdy = static_cast<i128>(b.y) - d.y;
  const i128 cdx = static_cast<i128>(c.x) - d.x, cdy = static_cast<i128>(c.y) - d.y;
  const i128 det = (adx * adx + ady * ady) * (bdx * cdy - cdx * bdy) +
                   (bdx * bdx + bdy * bdy) * (cdx * ady - adx * cdy) +
                   (cdx * cdx + cdy * cdy) * (adx * bdy - bdx * ady);
  return det > 0 ? 1 : det < 0 ? -1 : 0;
}
}  // namespace

int incircle_sign(const IPoint& a, const IPoint& b, const IPoint& c, const IPoint& d) noexcept {
  return incircle_exact(a, b, c, d);
}

namespace {
// The sign of the perturbed in-circle determinant when the exact one is 0.
int sos_tie(const std::array<IPoint, 4>& p, const std::array<std::int32_t, 4>& ids) noexcept {
  // The determinant with rows (x, y, x^2 + y^2, 1) of a, b, c, d is the in-circle value; its
  // derivative by the lift of row i is (-1)^i times the orientation of the other three rows. The
  // perturbed sign is that of the first non-zero derivative in priority order (ascending index).
  auto derivative = [&](int i) {
    std::array<IPoint, 3> rest{};
    for (int k = 0, m = 0; k < 4; ++k) {
      if (k != i) {
        rest[static_cast<std::size_t>(m++)] = p[static_cast<std::size_t>(k)];
      }
    }
    const std::int64_t o = orient2d(rest[0], rest[1], rest[2]);
    return o == 0 ? 0 : (o > 0) == (i % 2 == 0) ? 1 : -1;
  };
  // The lowest index decides unless the other three are collinear (then the full order).
  int first = 0;
  for (int k = 1; k < 4; ++k) {
    first = ids[static_cast<std::size_t>(k)] < ids[static_cast<std::size_t>(first)] ? k : first;
  }
  if (const int s = derivative(first); s != 0) {
    return s;
  }
  std::array<int, 4> order{0, 1, 2, 3};
  std::sort(order.begin(), order.end(),
            [&](int x, int y) {  // equal ids (not Delaunay's) by position, so order[0] is `first`
              const auto ix = ids[static_cast<std::size_t>(x)], iy = ids[static_cast<std::size_t>(y)];
              return ix < iy || (ix == iy && x < y);
            });
  for (std::size_t k = 1; k < order.size(); ++k) {
    if (const int s = derivative(order[k]); s != 0) {
      return s;
    }
  }
  return 0;
}
}  // namespace

int incircle_sos(const std::array<IPoint, 4>& p, const std::array<std::int32_t, 4>& ids) noexcept {
  const int s = incircle_exact(p[0], p[1], p[2], p[3]);
  return s != 0 ? s : sos_tie(p, ids);
}

void Delaunay::reserve(std::size_t max_points) {
  verts_.reserve(max_points + 3);
  keys_.reserve(max_points);
  keys_tmp_.reserve(max_points);
  tris_.reserve(2 * max_points + 8);
  stack_.reserve(2 * max_points + 8);
  out_.reserve(2 * max_points + 8);
}

void Delaunay::link(std::int32_t ref, std::int32_t to) noexcept {
  if (ref >= 0) {
    tris_[static_cast<std::size_t>(tri_of(ref))].n[static_cast<std::size_t>(edge_of(ref))] = to;
  }
}

// Visibility walk. Returns the triangle containing p; *on_edge = index of the edge p lies on, -1
// if strictly inside, 3 if p coincides with a vertex.
std::int32_t Delaunay::locate(const IPoint& p, int* on_edge) noexcept {
  std::int32_t t = last_;
  const std::size_t max_steps = 4 * tris_.size() + 16;
  for (std::size_t step = 0; step < max_steps; ++step) {
    const Tri& tri = tris_[static_cast<std::size_t>(t)];
    int zero = -1;
    int zeros = 0;
    bool moved = false;
    for (int i = 0; i < 3; ++i) {
      const std::int64_t o = orient2d(vertex(tri.v[static_cast<std::size_t>(next(i))]),
                                      vertex(tri.v[static_cast<std::size_t>(prev(i))]), p);
      if (o < 0 && tri.n[static_cast<std::size_t>(i)] >= 0) {
        t = tri_of(tri.n[static_cast<std::size_t>(i)]);
        moved = true;
        break;
      }
      if (o == 0) {
        zero = i;
        ++zeros;
      }
    }
    if (!moved) {
      *on_edge = zeros >= 2 ? 3 : zero;
      return t;
    }
  }
  // The walk cannot cycle on a Delaunay triangulation with exact predicates; keep a safe fallback.
  for (std::size_t k = 0; k < tris_.size(); ++k) {
    const Tri& tri = tris_[k];
    int zero = -1;
    int zeros = 0;
    bool inside = true;
    for (int i = 0; i < 3 && inside; ++i) {
      const std::int64_t o = orient2d(vertex(tri.v[static_cast<std::size_t>(next(i))]),
                                      vertex(tri.v[static_cast<std::size_t>(prev(i))]), p);
      inside = o >= 0;
      if (o == 0) {
        zero = i;
        ++zeros;
      }
    }
    if (inside) {
      *on_edge = zeros >= 2 ? 3 : zero;
      return static_cast<std::int32_t>(k);
    }
  }
  *on_edge = 3;
  return -1;
}

void Delaunay::legalize(std::int32_t start) {
  stack_.clear();
  stack_.push_back(start);
  while (!stack_.empty()) {
    const std::int32_t t = stack_.back();
    stack_.pop_back();
    Tri& tt = tris_[static_cast<std::size_t>(t)];
    const std::int32_t across = tt.n[0];  // the new point is always v[0]; check the edge opposite it
    if (across < 0) {
      continue;
    }
    const std::int32_t o = tri_of(across);
    const int j = edge_of(across);  // the shared edge is o's edge j
    Tri& to = tris_[static_cast<std::size_t>(o)];
    const std::int32_t p = tt.v[0], b = tt.v[1], c = tt.v[2];
    const std::int32_t q = to.v[static_cast<std::size_t>(j)];
    const IPoint vp = vertex(p), vb = vertex(b), vc = vertex(c), vq = vertex(q);
    const int in = incircle_exact(vp, vb, vc, vq);
    if ((in != 0 ? in : sos_tie({vp, vb, vc, vq}, {p, b, c, q})) <= 0) {
      continue;
    }
    const std::int32_t x = tt.n[1];                                   // across (c, p)
    const std::int32_t y = tt.n[2];                                   // across (p, b)
    const std::int32_t ob = to.n[static_cast<std::size_t>(next(j))];  // opposite c: edge (b, q)
    const std::int32_t oc = to.n[static_cast<std::size_t>(prev(j))];  // opposite b: edge (q, c)
    // The new edge (p, q) is tt's edge 1 and to's edge 2; y stays tt's edge 2.
    tt.v = {p, b, q};
    tt.n = {ob, edge_ref(o, 2), y};
    to.v = {p, q, c};
    to.n = {oc, x, edge_ref(t, 1)};
    link(ob, edge_ref(t, 0));
    link(x, edge_ref(o, 1));
    link(oc, edge_ref(o, 0));
    stack_.push_back(t);
    stack_.push_back(o);
  }
}

void Delaunay::insert(std::int32_t id) {
  const IPoint p = vertex(id);
  int edge = -1;
  const std::int32_t t = locate(p, &edge);
  if (t < 0 || edge == 3) {
    ++skipped_;  // duplicate point
    return;
  }
  if (edge < 0) {  // strictly inside: split into three
    const Tri old = tris_[static_cast<std::size_t>(t)];
    const std::int32_t a = old.v[0], b = old.v[1], c = old.v[2];
    const auto t1 = static_cast<std::int32_t>(tris_.size());
    const std::int32_t t2 = t1 + 1;
    tris_[static_cast<std::size_t>(t)] = {{id, b, c}, {old.n[0], edge_ref(t1, 2), edge_ref(t2, 1)}};
    tris_.push_back({{id, c, a}, {old.n[1], edge_ref(t2, 2), edge_ref(t, 1)}});
    tris_.push_back({{id, a, b}, {old.n[2], edge_ref(t, 2), edge_ref(t1, 1)}});
    link(old.n[1], edge_ref(t1, 0));
    link(old.n[2], edge_ref(t2, 0));
    last_ = t;
    legalize(t);
    legalize(t1);
    legalize(t2);
    return;
  }
  // On the edge opposite v[edge]: split this triangle and its neighbour into four.
  const Tri old = tris_[static_cast<std::size_t>(t)];
  const std::int32_t a = old.v[static_cast<std::size_t>(edge)];
  const std::int32_t b = old.v[static_cast<std::size_t>(next(edge))];
  const std::int32_t c = old.v[static_cast<std::size_t>(prev(edge))];
  const std::int32_t u_ref = old.n[static_cast<std::size_t>(edge)];     // the neighbour across (b, c)
  const std::int32_t nb = old.n[static_cast<std::size_t>(next(edge))];  // across (c, a)
  const std::int32_t nc = old.n[static_cast<std::size_t>(prev(edge))];  // across (a, b)
  if (u_ref < 0) {
    ++skipped_;  // on the super-triangle boundary: impossible for in-range points
    return;
  }
  const std::int32_t u = tri_of(u_ref);
  const int j = edge_of(u_ref);  // (b, c) is u's edge j
  const Tri uo = tris_[static_cast<std::size_t>(u)];
  const std::int32_t d = uo.v[static_cast<std::size_t>(j)];
  const std::int32_t ub = uo.n[static_cast<std::size_t>(next(j))];  // opposite c: edge (b, d)
  const std::int32_t uc = uo.n[static_cast<std::size_t>(prev(j))];  // opposite b: edge (d, c)
  const std::int32_t T1 = t, U1 = u;
  const auto T2 = static_cast<std::int32_t>(tris_.size());
  const std::int32_t U2 = T2 + 1;
  tris_[static_cast<std::size_t>(T1)] = {{id, a, b}, {nc, edge_ref(U2, 2), edge_ref(T2, 1)}};
  tris_[static_cast<std::size_t>(U1)] = {{id, d, c}, {uc, edge_ref(T2, 2), edge_ref(U2, 1)}};
  tris_.push_back({{id, c, a}, {nb, edge_ref(T1, 2), edge_ref(U1, 1)}});
  tris_.push_back({{id, b, d}, {ub, edge_ref(U1, 2), edge_ref(T1, 1)}});
  link(nc, edge_ref(T1, 0));
  link(uc, edge_ref(U1, 0));
  link(nb, edge_ref(T2, 0));
  link(ub, edge_ref(U2, 0));
  last_ = T1;
  legalize(T1);
  legalize(T2);
  legalize(U1);
  legalize(U2);
}

namespace {
// Index of cell (x, y) along the Hilbert curve over a 2^bits x 2^bits grid.
std::uint32_t hilbert_index(std::uint32_t x, std::uint32_t y, int bits) noexcept {
  std::uint32_t d = 0;
  for (std::uint32_t s = std::uint32_t{1} << (bits - 1); s > 0; s >>= 1) {
    const std::uint32_t rx = (x & s) != 0 ? 1 : 0;
    const std::uint32_t ry = (y & s) != 0 ? 1 : 0;
    d += s * s * ((3 * rx) ^ ry);
    // Quadrant rotation without branches (their outcome is a coin toss): reflect the lower bits
    // when rx = 1, ry = 0, then swap x and y when ry = 0.
    const std::uint32_t reflect = (0u - (rx & (ry ^ 1u))) & (s - 1);
    x ^= reflect;
    y ^= reflect;
    const std::uint32_t swap = (x ^ y) & (0u - (ry ^ 1u));
    x ^= swap;
    y ^= swap;
  }
  return d;
}
}  // namespace

std::span<const TriangleIdx> Delaunay::triangulate(std::span<const IPoint> points, Order order) {
  skipped_ = 0;
  tris_.clear();
  out_.clear();
  keys_.clear();
  const auto n = static_cast<std::int32_t>(points.size());
  verts_.assign(points.begin(), points.end());
  verts_.insert(verts_.end(), {IPoint{-kSuper, -kSuper}, IPoint{kSuper, -kSuper}, IPoint{0, kSuper}});
  tris_.push_back({{n, n + 1, n + 2}, {-1, -1, -1}});
  last_ = 0;
  std::int32_t x0 = kMaxCoord, y0 = kMaxCoord, x1 = -kMaxCoord, y1 = -kMaxCoord;
  for (std::int32_t i = 0; i < n; ++i) {
    const IPoint& p = points[static_cast<std::size_t>(i)];
    if (p.x < -kMaxCoord || p.x > kMaxCoord || p.y < -kMaxCoord || p.y > kMaxCoord) {
      ++skipped_;
      continue;
    }
    keys_.push_back(static_cast<std::uint64_t>(i));
    x0 = std::min(x0, p.x);
    y0 = std::min(y0, p.y);
    x1 = std::max(x1, p.x);
    y1 = std::max(y1, p.y);
  }
  if (order == Order::hilbert && keys_.size() > 1) {
    // Cells of 8 x 8 units along the curve (coarser where the points span more than 2^19 units,
    // so that the curve index fits 32 bits); within a cell, input order. An LSD radix sort on the
    // curve index (8 bits a pass) keeps equal keys in input order, so of duplicate points the
    // lowest index is inserted first, as in input order.
    const auto extent = static_cast<std::uint32_t>(std::max(x1 - x0, y1 - y0));
    int cell = 3;
    while ((extent >> cell) >= (std::uint32_t{1} << 16)) {
      ++cell;
    }
    const int bits = std::max(1, static_cast<int>(std::bit_width(extent >> cell)));  // <= 16
    for (auto& k : keys_) {
      const IPoint& p = points[static_cast<std::size_t>(k)];
      const std::uint32_t h = hilbert_index(static_cast<std::uint32_t>(p.x - x0) >> cell,
                                            static_cast<std::uint32_t>(p.y - y0) >> cell, bits);
      k |= static_cast<std::uint64_t>(h) << 32;
    }
    keys_tmp_.resize(keys_.size());
    for (int shift = 32; shift < 32 + 2 * bits; shift += 8) {
      std::array<std::uint32_t, 257> count{};
      for (const auto k : keys_) {
        ++count[((k >> shift) & 0xFF) + 1];
      }
      for (std::size_t b = 1; b < count.size(); ++b) {
        count[b] += count[b - 1];
      }
      for (const auto k : keys_) {
        keys_tmp_[count[(k >> shift) & 0xFF]++] = k;
      }
      keys_.swap(keys_tmp_);
    }
  }
  for (const auto k : keys_) {
    insert(static_cast<std::int32_t>(k & 0xFFFFFFFFu));
  }
  for (const Tri& t : tris_) {
    if (t.v[0] < n && t.v[1] < n && t.v[2] < n) {
      out_.push_back({t.v[0], t.v[1], t.v[2]});
    }
  }
  return out_;
}

}  // namespace ts::kernels
