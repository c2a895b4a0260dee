// ELAS pipeline (see ts/kernels/stereo/elas.hpp). The integer kernels live in elas_kernels.cpp.
#include "ts/kernels/stereo/elas.hpp"

#include <algorithm>
#include <array>
#include <bit>
#include <chrono>
#include <cmath>
#include <cstring>
#include <stdexcept>
#include <string>
#include <vector>

#include "ts/kernels/geometry/delaunay.hpp"
#include "ts/kernels/stereo/elas_kernels.hpp"

namespace ts::kernels::stereo {
namespace {

using Clock = std::chrono::steady_clock;
double ms_since(Clock::time_point t0) { return std::chrono::duration<double, std::milli>(Clock::now() - t0).count(); }

struct Support {
  std::int32_t u, v, d;
};

struct Plane {
  float a = 0, b = 0, c = 0;  ///< d = a u + b v + c in this image's coordinates
  bool valid = false;         ///< prior applies
};

constexpr float kInvalid = -10.0f;  // internal marker (any negative value is invalid)

bool solve_plane(const std::array<double, 3>& x, const std::array<double, 3>& y, const std::array<double, 3>& d,
                 Plane& out) {
  // [x y 1] [a b c]^T = d by Cramer's rule.
  const double det = x[0] * (y[1] - y[2]) - y[0] * (x[1] - x[2]) + (x[1] * y[2] - x[2] * y[1]);
  if (std::abs(det) < 1e-9) {
    out = Plane{};
    return false;
  }
  const double da = d[0] * (y[1] - y[2]) - y[0] * (d[1] - d[2]) + (d[1] * y[2] - d[2] * y[1]);
  const double db = x[0] * (d[1] - d[2]) - d[0] * (x[1] - x[2]) + (x[1] * d[2] - x[2] * d[1]);
  const double dc =
      x[0] * (y[1] * d[2] - y[2] * d[1]) - y[0] * (x[1] * d[2] - x[2] * d[1]) + d[0] * (x[1] * y[2] - x[2] * y[1]);
  out.a = static_cast<float>(da / det);
  out.b = static_cast<float>(db / det);
  out.c = static_cast<float>(dc / det);
  return true;
}

}  // namespace

std::string_view to_string(ElasPreset p) noexcept { return p == ElasPreset::robotics ? "robotics" : "middlebury"; }

ElasParams elas_params(ElasPreset preset) {
  ElasParams p;
  if (preset == ElasPreset::robotics) {
    p.support_threshold = 0.85f;
    p.add_corners = false;
    p.gamma = 3.0f;
    p.sradius = 2.0f;
    p.match_texture = 1;
    p.ipol_gap_width = 3;
    p.filter_median = false;
    p.filter_adaptive_mean = true;
  }
  return p;
}

struct Elas::Impl {
  ElasParams p;
  int w, h;
  int band_radius;
  std::vector<int> prior;  ///< prior[|d - d_plane|] inside the band
  Image<std::uint8_t> du, dv, desc_l, desc_r;
  int lat_w, lat_h;  ///< support lattice size
  std::vector<std::int16_t> lattice;
  std::vector<std::int16_t> redun_found;   ///< per lattice column: directions holding a similar point
  Image<std::int16_t> lat_pad, lat_count;  ///< lattice with a -1 border of incon_window_size; consistency counts
  std::vector<Support> supports;
  std::vector<IPoint> pts_l, pts_r;
  Delaunay tri_l, tri_r;
  std::vector<TriangleIdx> tris_l, tris_r;
  std::vector<Plane> planes_l, planes_r;
  int grid_w, grid_h, grid_stride;
  int mark_words = 0;                              ///< 64-bit words of one cell's disparity bitset
  std::vector<std::uint64_t> marks;                ///< per cell: the disparities marked by its support points
  std::vector<std::uint64_t> dilated;              ///< a grid row's 3x3 unions (bitsets)
  std::vector<std::int16_t> grid_l, grid_r;        ///< per cell: count, then sorted disparities
  std::vector<std::int16_t> pairs_l, pairs_r;      ///< per cell: merge_cell_pairs with the next cell
  std::vector<TriangleScan> scans;                 ///< the triangle scan's triangles (scan_triangles)
  Image<std::int16_t> plane_map_l, plane_map_r;    ///< plane_code of the triangle covering each pixel
  Image<float> d1, d2, tmp, sub, raw;              ///< sub: sub-pixel offsets of the left matches; raw: d1 as matched
  std::vector<std::int32_t> seg_parent, seg_size;  ///< union-find over the row runs (a run per pixel at most)
  std::vector<std::int32_t> run_row_a, run_row_b;  ///< run count before each 64-pixel word, two rows
  int seg_words = 0;                               ///< 64-bit words of a row mask
  std::vector<std::uint64_t> seg_start, seg_left;  ///< per row: run starts, left joins (segments)
  std::vector<std::uint64_t> seg_up;               ///< one row's joins to the row above
  ElasStats stats;

  Impl(const ElasParams& params, int width, int height);
  int match_support(int u, int v, bool right_image);
  void compute_supports();
  void triangulate();
  void build_grid(bool right_image, std::vector<std::int16_t>& grid, std::vector<std::int16_t>& pairs);
  void scan_triangles(bool right_image, Image<std::int16_t>& map);
  void dense_match(bool right_image);
  void check_and_remove_small_segments();  // left/right check, then small segments
  void interpolate_gaps();
  void adaptive_mean();
  void median();
};

Elas::Impl::Impl(const ElasParams& params, int width, int height) : p(params), w(width), h(height) {
  auto bad = [](const std::string& what) { throw std::invalid_argument("ELAS: " + what); };
  if (w < 16 || h < 16 || w > 32767 || h > 32767) {
    bad("image " + std::to_string(w) + "x" + std::to_string(h) + " is outside 16x16 .. 32767x32767");
  }
  if (p.disp_min < 0 || p.disp_max < p.disp_min + 10 || p.disp_max > 1023) {
    bad("disparity range [" + std::to_string(p.disp_min) + ", " + std::to_string(p.disp_max) +
        "] must satisfy 0 <= min, min + 10 <= max <= 1023");
  }
  if (p.candidate_stepsize < 2 || p.grid_size < 1 || !(p.sigma > 0) || !(p.beta > 0) || !(p.gamma > 0) ||
      !std::isfinite(p.sigma) || !std::isfinite(p.beta) || !std::isfinite(p.gamma)) {
    bad("candidate_stepsize >= 2, grid_size >= 1 and finite positive sigma, beta, gamma are required");
  }
  // The plane band sigma * sradius wide: at most the disparity range (the matching's contract
  // bounds it; a wider band would only repeat every disparity).
  if (!(p.sradius >= 0) || !(p.sigma * p.sradius <= 1023.0f)) {
    bad("the plane band sigma * sradius = " + std::to_string(p.sigma * p.sradius) + " must lie in [0, 1023]");
  }
  if (!(p.support_threshold > 0 && p.support_threshold <= 1) || !(p.speckle_sim_threshold >= 0) ||
      !std::isfinite(p.speckle_sim_threshold)) {
    bad("support_threshold must lie in (0, 1] and speckle_sim_threshold be finite and >= 0");
  }
  band_radius = std::max(static_cast<int>(std::ceil(p.sigma * p.sradius)), 2);
  const double gamma = static_cast<double>(p.gamma), sigma = static_cast<double>(p.sigma),
               beta = static_cast<double>(p.beta);
  for (int k = 0; k <= band_radius; ++k) {
    const double dd = static_cast<double>(k);
    prior.push_back(
        static_cast<int>((-std::log(gamma + std::exp(-dd * dd / (2.0 * sigma * sigma))) + std::log(gamma)) / beta));
  }
  du.reset(w, h);
  dv.reset(w, h);
  desc_l.reset(w, h, kDescBytes);
  desc_r.reset(w, h, kDescBytes);
  lat_w = w / p.candidate_stepsize + 1;
  lat_h = h / p.candidate_stepsize + 1;
  lattice.resize(static_cast<std::size_t>(lat_w) * static_cast<std::size_t>(lat_h));
  redun_found.resize(static_cast<std::size_t>(lat_w));
  if (p.incon_window_size < 0 || p.incon_window_size > 90) {
    bad("incon_window_size must be in [0, 90]");
  }
  lat_pad.reset(lat_w + 2 * p.incon_window_size, lat_h + 2 * p.incon_window_size);
  for (int y = 0; y < lat_pad.height(); ++y) {
    std::fill(lat_pad.row(y), lat_pad.row(y) + lat_pad.width(), static_cast<std::int16_t>(-1));
  }
  lat_count.reset(lat_w, lat_h);
  const std::size_t max_support = lattice.size() + 8;
  supports.reserve(max_support);
  pts_l.reserve(max_support);
  pts_r.reserve(max_support);
  tri_l.reserve(max_support);
  tri_r.reserve(max_support);
  tris_l.reserve(2 * max_support + 8);
  tris_r.reserve(2 * max_support + 8);
  planes_l.reserve(2 * max_support + 8);
  planes_r.reserve(2 * max_support + 8);
  grid_w = (w + p.grid_size - 1) / p.grid_size;
  grid_h = (h + p.grid_size - 1) / p.grid_size;
  grid_stride = p.disp_max + 2;
  const auto cells = static_cast<std::size_t>(grid_w) * static_cast<std::size_t>(grid_h);
  mark_words = (p.disp_max + 1 + 63) / 64;
  marks.resize(cells * static_cast<std::size_t>(mark_words));
  dilated.resize(static_cast<std::size_t>(grid_w) * static_cast<std::size_t>(mark_words));
  grid_l.resize(cells * static_cast<std::size_t>(grid_stride));
  grid_r.resize(cells * static_cast<std::size_t>(grid_stride));
  pairs_l.resize(grid_l.size());  // a union holds at most disp_max + 1 disparities: the same stride
  pairs_r.resize(grid_r.size());
  d1.reset(w, h);
  plane_map_l.reset(w, h);
  plane_map_r.reset(w, h);
  sub.reset(w, h);
  raw.reset(w, h);
  d2.reset(w, h);
  tmp.reset(w, h);
  seg_parent.resize(static_cast<std::size_t>(w) * static_cast<std::size_t>(h));
  seg_size.resize(seg_parent.size());
  run_row_a.resize(static_cast<std::size_t>(w));
  run_row_b.resize(static_cast<std::size_t>(w));
  seg_words = (w + 63) / 64;
  seg_start.resize(static_cast<std::size_t>(seg_words) * static_cast<std::size_t>(h));
  seg_left.resize(seg_start.size());
  seg_up.resize(static_cast<std::size_t>(seg_words));
}

// Best disparity of lattice point (u, v) by the 4-corner descriptor SAD, or -1 (libelas
// computeMatchingDisparity). right_image: match the right image's point against the left image.
int Elas::Impl::match_support(int u, int v, bool right_image) {
  const Image<std::uint8_t>& own = right_image ? desc_r : desc_l;
  const Image<std::uint8_t>& other = right_image ? desc_l : desc_r;
  if (descriptor_texture(own.row(v) + static_cast<std::ptrdiff_t>(u) * kDescBytes) < p.support_texture) {
    return -1;
  }
  const int d_lo = p.disp_min;
  const int d_hi = std::min(p.disp_max, right_image ? w - u - 5 : u - 5);
  if (d_hi - d_lo < 10) {
    return -1;
  }
  const int count = d_hi - d_lo + 1;
  const std::uint8_t* l[4];
  const std::uint8_t* r[4];
  int i = 0;
  for (const int dy : {-2, 2}) {
    for (const int dx : {-2, 2}) {
      l[i] = own.row(v + dy) + static_cast<std::ptrdiff_t>(u + dx) * kDescBytes;
      r[i] = other.row(v + dy) + static_cast<std::ptrdiff_t>(u + dx) * kDescBytes;
      ++i;
    }
  }
  // Best and second-best cost over all disparities (no non-maximum suppression); ties keep the
  // smaller disparity. The right image's run is over -d_hi..-d_lo (the left image lies at +d).
  const SupportBest sb =
      right_image ? support_best_run(l, r, -d_hi, count, false) : support_best_run(l, r, d_lo, count, true);
  const int best_d = sb.index < 0 ? -1 : right_image ? d_hi - sb.index : d_lo + sb.index;
  const std::uint32_t best = sb.best, second = sb.second;
  if (best_d >= 0 && static_cast<float>(best) < p.support_threshold * static_cast<float>(second)) {
    return best_d;
  }
  return -1;
}

void Elas::Impl::compute_supports() {
  const int step = p.candidate_stepsize;
  std::fill(lattice.begin(), lattice.end(), static_cast<std::int16_t>(-1));
  for (int lv = 1; lv < lat_h; ++lv) {
    const int v = lv * step;
    if (v < 5 || v > h - 6) {
      continue;
    }
    for (int lu = 1; lu < lat_w; ++lu) {
      const int u = lu * step;
      if (u < 5 || u > w - 6) {
        continue;
      }
      const int d = match_support(u, v, false);
      if (d < 0) {
        continue;
      }
      const int d_back = match_support(u - d, v, true);
      if (d_back >= 0 && std::abs(d - d_back) <= p.lr_threshold) {
        lattice[static_cast<std::size_t>(lv * lat_w + lu)] = static_cast<std::int16_t>(d);
      }
    }
  }
  auto at = [&](int lu, int lv) -> std::int16_t& { return lattice[static_cast<std::size_t>(lv * lat_w + lu)]; };
  // Lattice consistency, in place as libelas does it: column by column (libelas's loops run over
  // u outside, v inside), a point is removed when fewer than incon_min_support points of its
  // window (itself included, points removed before it left out) agree with it. The counts on the
  // lattice as matched come from one SIMD pass; each removal then takes itself out of the counts
  // of the later points of its window it agreed with.
  const int r = p.incon_window_size, th = p.incon_threshold;
  for (int lv = 0; lv < lat_h; ++lv) {
    std::copy(&at(0, lv), &at(0, lv) + lat_w, lat_pad.row(lv + r) + r);
  }
  support_counts(lat_pad.cview(), r, th, lat_count);
  for (int lu = 0; lu < lat_w; ++lu) {
    for (int lv = 0; lv < lat_h; ++lv) {
      const int d = at(lu, lv);
      if (d < 0 || lat_count.row(lv)[lu] >= p.incon_min_support) {
        continue;
      }
      at(lu, lv) = -1;
      for (int y = std::max(0, lv - r); y <= std::min(lat_h - 1, lv + r); ++y) {
        for (int x = y <= lv ? lu + 1 : lu; x <= std::min(lat_w - 1, lu + r); ++x) {
          const int dn = at(x, y);
          lat_count.row(y)[x] =
              static_cast<std::int16_t>(lat_count.row(y)[x] - (dn >= 0 && std::abs(d - dn) <= th ? 1 : 0));
        }
      }
    }
  }
  // Redundancy removal, in place, as libelas does it: a point goes when both directions, within
  // kRedunDist lattice steps, hold a point of a disparity within kRedunThreshold; vertically over
  // the whole lattice first (row by row, so the rows above are already thinned), then
  // horizontally (left to right, so the points to the left are). Within a row the vertical
  // pass's points do not see each other, so it runs over whole rows; the horizontal pass's right
  // side is not yet thinned when a point is reached, so it is found for the whole row first.
  constexpr int kRedunDist = 5;
  constexpr int kRedunThreshold = 1;
  auto close = [](int d, int dn) { return dn >= 0 && std::abs(d - dn) <= kRedunThreshold; };
  std::int16_t* found = redun_found.data();
  for (int lv = 0; lv < lat_h; ++lv) {
    std::int16_t* row = &at(0, lv);
    std::fill(found, found + lat_w, std::int16_t{0});
    for (int k = 1; k <= kRedunDist; ++k) {
      if (lv - k >= 0) {
        const std::int16_t* up = &at(0, lv - k);
        for (int lu = 0; lu < lat_w; ++lu) {
          found[lu] = static_cast<std::int16_t>(found[lu] | (close(row[lu], up[lu]) ? 1 : 0));
        }
      }
      if (lv + k < lat_h) {
        const std::int16_t* down = &at(0, lv + k);
        for (int lu = 0; lu < lat_w; ++lu) {
          found[lu] = static_cast<std::int16_t>(found[lu] | (close(row[lu], down[lu]) ? 2 : 0));
        }
      }
    }
    for (int lu = 0; lu < lat_w; ++lu) {
      row[lu] = found[lu] == 3 ? std::int16_t{-1} : row[lu];
    }
  }
  for (int lv = 0; lv < lat_h; ++lv) {
    std::int16_t* row = &at(0, lv);
    std::fill(found, found + lat_w, std::int16_t{0});
    for (int k = 1; k <= kRedunDist; ++k) {
      for (int lu = 0; lu + k < lat_w; ++lu) {
        found[lu] = static_cast<std::int16_t>(found[lu] | (close(row[lu], row[lu + k]) ? 1 : 0));
      }
    }
    for (int lu = 0; lu < lat_w; ++lu) {
      const int d = row[lu];
      if (d < 0 || found[lu] == 0) {
        continue;
      }
      bool left = false;
      for (int k = 1; k <= kRedunDist && lu - k >= 0; ++k) {
        left = left || close(d, row[lu - k]);
      }
      if (left) {
        row[lu] = -1;
      }
    }
  }
  supports.clear();
  for (int lv = 0; lv < lat_h; ++lv) {
    for (int lu = 0; lu < lat_w; ++lu) {
      if (at(lu, lv) >= 0) {
        supports.push_back({lu * step, lv * step, at(lu, lv)});
      }
    }
  }
  if (p.add_corners && !supports.empty()) {
    const std::size_t n = supports.size();
    auto nearest_d = [&](int u, int v) {
      long best = -1;
      int d = 0;
      for (std::size_t i = 0; i < n; ++i) {
        const long du_ = supports[i].u - u, dv_ = supports[i].v - v;
        const long dist = du_ * du_ + dv_ * dv_;
        if (best < 0 || dist < best) {
          best = dist;
          d = supports[i].d;
        }
      }
      return d;
    };
    const int d_tl = nearest_d(0, 0), d_tr = nearest_d(w - 1, 0), d_bl = nearest_d(0, h - 1),
              d_br = nearest_d(w - 1, h - 1);
    supports.push_back({0, 0, d_tl});
    supports.push_back({0, h - 1, d_bl});
    supports.push_back({w - 1, 0, d_tr});
    supports.push_back({w - 1, h - 1, d_br});
    // The right image's right border: points whose right-image column is w - 1.
    supports.push_back({w - 1 + d_tr, 0, d_tr});
    supports.push_back({w - 1 + d_br, h - 1, d_br});
  }
}

void Elas::Impl::triangulate() {
  pts_l.clear();
  pts_r.clear();
  for (const auto& s : supports) {
    pts_l.push_back({s.u, s.v});
    pts_r.push_back({s.u - s.d, s.v});
  }
  const auto tl = tri_l.triangulate(pts_l);
  tris_l.assign(tl.begin(), tl.end());
  const auto tr = tri_r.triangulate(pts_r);
  tris_r.assign(tr.begin(), tr.end());
  // Planes in both images; the prior needs a well-posed plane with |a| < 0.7 in both.
  auto planes_of = [&](const std::vector<TriangleIdx>& tris, bool right_image, std::vector<Plane>& planes) {
    planes.clear();
    for (const auto& t : tris) {
      std::array<double, 3> x_own{}, x_other{}, y{}, d{};
      for (int k = 0; k < 3; ++k) {
        const Support& s = supports[static_cast<std::size_t>(t[static_cast<std::size_t>(k)])];
        const double ul = s.u, ur = s.u - s.d;
        x_own[static_cast<std::size_t>(k)] = right_image ? ur : ul;
        x_other[static_cast<std::size_t>(k)] = right_image ? ul : ur;
        y[static_cast<std::size_t>(k)] = s.v;
        d[static_cast<std::size_t>(k)] = s.d;
      }
      Plane own, other;
      const bool ok = solve_plane(x_own, y, d, own) && solve_plane(x_other, y, d, other);
      own.valid = ok && std::abs(own.a) < 0.7f && std::abs(other.a) < 0.7f;
      planes.push_back(own);
    }
  };
  planes_of(tris_l, false, planes_l);
  planes_of(tris_r, true, planes_r);
}

void Elas::Impl::build_grid(bool right_image, std::vector<std::int16_t>& grid, std::vector<std::int16_t>& pairs) {
  // Disparity bitsets per cell: each support point marks d - 1, d, d + 1 in its cell; a cell's
  // candidates are the union over its 3x3 neighbourhood (clamped borders), ascending.
  const auto words = static_cast<std::size_t>(mark_words);
  std::fill(marks.begin(), marks.end(), 0);
  auto cell_bits = [&](int cx, int cy) {
    return marks.data() +
           (static_cast<std::size_t>(cy) * static_cast<std::size_t>(grid_w) + static_cast<std::size_t>(cx)) * words;
  };
  for (const auto& s : supports) {
    const int u = std::clamp(right_image ? s.u - s.d : s.u, 0, w - 1);
    std::uint64_t* bits = cell_bits(u / p.grid_size, std::clamp(s.v, 0, h - 1) / p.grid_size);
    for (int d = std::max(s.d - 1, p.disp_min); d <= std::min(s.d + 1, p.disp_max); ++d) {
      bits[static_cast<std::size_t>(d) >> 6] |= std::uint64_t{1} << (d & 63);
    }
  }
  for (int cy = 0; cy < grid_h; ++cy) {
    // The row's 3x3 unions as bitsets, then each cell's list and each pair's merged list read off
    // them (cell_lists_from_bits).
    for (int cx = 0; cx < grid_w; ++cx) {
      std::uint64_t* un = dilated.data() + static_cast<std::size_t>(cx) * words;
      std::fill(un, un + words, 0);
      for (int y = std::max(0, cy - 1); y <= std::min(grid_h - 1, cy + 1); ++y) {
        for (int x = std::max(0, cx - 1); x <= std::min(grid_w - 1, cx + 1); ++x) {
          const std::uint64_t* bits = cell_bits(x, y);
          for (std::size_t k = 0; k < words; ++k) {
            un[k] |= bits[k];
          }
        }
      }
    }
    const std::size_t row_start =
        static_cast<std::size_t>(cy) * static_cast<std::size_t>(grid_w) * static_cast<std::size_t>(grid_stride);
    cell_lists_from_bits(dilated.data(), grid_w, mark_words, grid.data() + row_start, pairs.data() + row_start,
                         grid_stride);
  }
}

// libelas's triangle scan: corners sorted by u; columns [A_u, B_u) between lines AC and AB, then
// [B_u, C_u) between AC and BC; rows [min, max) of the two edge lines, truncated; u in [2, w-2).
// Later triangles overwrite earlier ones, as in libelas; scan_triangles writes the rows of a chunk
// of columns at a time.
void Elas::Impl::scan_triangles(bool right_image, Image<std::int16_t>& map) {
  const auto& tris = right_image ? tris_r : tris_l;
  const auto& planes = right_image ? planes_r : planes_l;
  scans.clear();
  for (std::size_t t = 0; t < tris.size(); ++t) {
    std::array<std::array<float, 2>, 3> c{};
    for (int k = 0; k < 3; ++k) {
      const Support& s = supports[static_cast<std::size_t>(tris[t][static_cast<std::size_t>(k)])];
      c[static_cast<std::size_t>(k)] = {static_cast<float>(right_image ? s.u - s.d : s.u), static_cast<float>(s.v)};
    }
    // A stable insertion sort by u (equal u keep their order, as std::sort's does for three).
    if (c[1][0] < c[0][0]) {
      std::swap(c[0], c[1]);
    }
    if (c[2][0] < c[1][0]) {
      std::swap(c[1], c[2]);
      if (c[1][0] < c[0][0]) {
        std::swap(c[0], c[1]);
      }
    }
    TriangleScan sc;
    sc.au = c[0][0];
    sc.av = c[0][1];
    sc.bu = c[1][0];
    sc.bv = c[1][1];
    const float cu = c[2][0], cv = c[2][1];
    if (cu <= sc.au) {
      continue;
    }
    sc.ac = (cv - sc.av) / (cu - sc.au);
    sc.ab = sc.bu > sc.au ? (sc.bv - sc.av) / (sc.bu - sc.au) : 0.0f;
    sc.bc = cu > sc.bu ? (cv - sc.bv) / (cu - sc.bu) : 0.0f;
    sc.u_begin = std::max(static_cast<int>(sc.au), 2);
    sc.u_end = std::min(static_cast<int>(cu), w - 2);
    sc.pa = planes[t].a;
    sc.pb = planes[t].b;
    sc.pc = planes[t].c;
    sc.valid = planes[t].valid;
    // The corners' rows bound every edge row; a row of margin each side for the rounding of the
    // edge values (the scan clips to the bound).
    sc.v_begin = static_cast<int>(std::min({sc.av, sc.bv, cv})) - 1;
    sc.v_end = static_cast<int>(std::max({sc.av, sc.bv, cv})) + 2;
    if (sc.u_end > sc.u_begin) {
      scans.push_back(sc);
    }
  }
  kernels::stereo::scan_triangles(scans, map.view());
}

void Elas::Impl::dense_match(bool right_image) {
  // The plane of the triangle covering each pixel (the last one, as libelas's overwriting scan
  // leaves it), then each row matched by match_row.
  Image<std::int16_t>& map = right_image ? plane_map_r : plane_map_l;
  Image<float>& out = right_image ? d2 : d1;
  // match_row writes every pixel of [2, w - 2); the two columns each side have no estimate.
  constexpr int kBorder = 2;
  for (int v = 0; v < h; ++v) {
    std::fill(map.row(v), map.row(v) + w, kNoPlane);
    std::fill(out.row(v), out.row(v) + std::min(kBorder, w), kInvalid);
    std::fill(out.row(v) + std::max(w - kBorder, 0), out.row(v) + w, kInvalid);
  }
  scan_triangles(right_image, map);
  const Image<std::uint8_t>& own = right_image ? desc_r : desc_l;
  const Image<std::uint8_t>& other = right_image ? desc_l : desc_r;
  const auto& grid = right_image ? grid_r : grid_l;
  const auto& pairs = right_image ? pairs_r : pairs_l;
  MatchRowArgs a;
  a.width = w;
  a.other_sign = right_image ? -1 : 1;
  a.disp_min = p.disp_min;
  a.disp_max = p.disp_max;
  a.band_radius = band_radius;
  a.prior = prior.data();
  a.match_texture = p.match_texture;
  a.dense = p.dense;
  a.no_match = kInvalid;
  a.cell_stride = grid_stride;
  a.pair_stride = grid_stride;
  a.grid_size = p.grid_size;
  for (int v = 0; v < h; ++v) {
    const int vd = std::clamp(v, 2, h - 3);
    a.v = v;
    a.own_row = own.row(vd);
    a.other_row = other.row(vd);
    a.plane_row = map.row(v);
    a.out_row = out.row(v);
    a.sub_row = right_image || !p.subpixel ? nullptr : sub.row(v);
    const std::ptrdiff_t grid_row = static_cast<std::ptrdiff_t>(v / p.grid_size) * grid_w * grid_stride;
    a.cells = p.dense ? nullptr : grid.data() + grid_row;
    a.pairs = p.dense ? nullptr : pairs.data() + grid_row;
    a.u_begin = kBorder;
    a.u_end = std::max(w - kBorder, kBorder);
    match_row(a);
  }
}

void Elas::Impl::check_and_remove_small_segments() {
  // 4-connected segments of similar disparity (neighbours both valid, |delta| <=
  // speckle_sim_threshold) smaller than speckle_size pixels become invalid. The segments are the
  // connected components of that neighbour graph (what libelas's flood fill finds), built as
  // union-find over the row runs (horizontal chains of similar neighbours) from per-row neighbour
  // bits (segment_masks_row): a run starts where a valid pixel does not join its left neighbour,
  // and two runs are united where a pixel joins the one above it — once per stretch of such
  // pixels, since runs only change at run starts. A second pass walks the same runs and clears the
  // small components.
  const float thr = p.speckle_sim_threshold;
  const int words = seg_words;
  std::int32_t* parent = seg_parent.data();
  std::int32_t* size = seg_size.data();
  auto find = [&](std::int32_t x) {
    while (parent[x] != x) {
      parent[x] = parent[parent[x]];
      x = parent[x];
    }
    return x;
  };
  auto next = [&](const std::uint64_t* m, int from, bool set) { return next_bit(m, w, from, set); };
  // The run holding pixel u of a row is the row's last run start at or before u: its id is the
  // run count before the row plus the number of starts up to u, less one (cum: the count before
  // each 64-pixel word).
  std::int32_t* cur = run_row_a.data();
  std::int32_t* prev = run_row_b.data();
  auto run_of = [](const std::int32_t* cum, const std::uint64_t* start, int u) {
    const int k = u >> 6;
    return cum[k] + std::popcount(start[k] & (~std::uint64_t{0} >> (63 - (u & 63)))) - 1;
  };
  std::uint64_t* up_join = seg_up.data();
  std::int32_t runs = 0;
  for (int v = 0; v < h; ++v) {
    // The left/right check of the row first, while it is in cache: a left disparity is kept only
    // if the right map at u - d agrees within lr_threshold; the checked row is also the one the
    // sub-pixel offsets are kept for (raw).
    lr_check_row(d1.row(v), d2.row(v), w, static_cast<float>(p.lr_threshold), kInvalid);
    if (p.subpixel) {
      std::copy(d1.row(v), d1.row(v) + w, raw.row(v));
    }
    std::uint64_t* start = seg_start.data() + static_cast<std::ptrdiff_t>(v) * words;
    std::uint64_t* left = seg_left.data() + static_cast<std::ptrdiff_t>(v) * words;
    segment_masks_row(d1.row(v), v > 0 ? d1.row(v - 1) : nullptr, w, thr, start, left, up_join);
    std::int32_t before = runs;
    for (int k = 0; k < words; ++k) {
      start[k] &= ~left[k];  // valid and not joined to the left
      cur[k] = before;
      before += std::popcount(start[k]);
    }
    for (int s = next(start, 0, true); s < w;) {
      const int e = next(left, s + 1, false);
      parent[runs] = runs;
      size[runs] = e - s;
      ++runs;
      s = next(start, e, true);
    }
    if (v > 0) {
      const std::uint64_t* start_up = start - words;
      std::uint64_t carry = 0;
      for (int k = 0; k < words; ++k) {
        const std::uint64_t m = up_join[k];
        std::uint64_t bits = (m & ~((m << 1) | carry)) | (m & (start[k] | start_up[k]));
        carry = m >> 63;
        for (; bits != 0; bits &= bits - 1) {
          const int u = (k << 6) + std::countr_zero(bits);
          std::int32_t ra = find(run_of(cur, start, u)), rb = find(run_of(prev, start_up, u));
          if (ra != rb) {
            if (size[ra] < size[rb]) {
              std::swap(ra, rb);
            }
            parent[rb] = ra;
            size[ra] += size[rb];
          }
        }
      }
    }
    std::swap(cur, prev);
  }
  // The same runs again, in the same order: clear those of small components.
  runs = 0;
  for (int v = 0; v < h; ++v) {
    const std::uint64_t* start = seg_start.data() + static_cast<std::ptrdiff_t>(v) * words;
    const std::uint64_t* left = seg_left.data() + static_cast<std::ptrdiff_t>(v) * words;
    float* row = d1.row(v);
    for (int s = next(start, 0, true); s < w;) {
      const int e = next(left, s + 1, false);
      if (size[find(runs++)] < p.speckle_size) {
        std::fill(row + s, row + e, kInvalid);
      }
      s = next(start, e, true);
    }
  }
}

void Elas::Impl::interpolate_gaps() {
  // Fill runs of 1..ipol_gap_width invalid pixels between two valid ones: their mean when close
  // (< 3 px apart), else the smaller (background) one. Rows, then columns.
  interpolate_rows(d1, p.ipol_gap_width, false);
  interpolate_columns(d1, p.ipol_gap_width, false);
  if (p.add_corners) {  // the 2014 release also extrapolates to the borders (rows, then columns)
    interpolate_rows(d1, 0, true);
    interpolate_columns(d1, 0, true);
  }
}

void Elas::Impl::adaptive_mean() {
  adaptive_mean_pass(d1.cview(), tmp, true);
  adaptive_mean_pass(tmp.cview(), d1, false);
}

void Elas::Impl::median() {
  median_pass(d1.cview(), tmp, true);
  median_pass(tmp.cview(), d1, false);
}

Elas::Elas(const ElasParams& params, int width, int height) : impl_(new Impl(params, width, height)) {}
Elas::~Elas() { delete impl_; }
const ElasStats& Elas::stats() const noexcept { return impl_->stats; }
const ElasParams& Elas::params() const noexcept { return impl_->p; }

Status Elas::compute(ImageView<const std::uint8_t> left, ImageView<const std::uint8_t> right,
                     ImageView<float> disparity) {
  Impl& m = *impl_;
  const auto check = [&](const char* name, int w, int h, int c) {
    if (w != m.w || h != m.h || c != 1) {
      throw std::invalid_argument(std::string("ELAS: ") + name + " is " + std::to_string(w) + "x" + std::to_string(h) +
                                  "x" + std::to_string(c) + ", expected " + std::to_string(m.w) + "x" +
                                  std::to_string(m.h) + " with 1 channel");
    }
  };
  check("the left image", left.width(), left.height(), left.channels());
  check("the right image", right.width(), right.height(), right.channels());
  check("the disparity map", disparity.width(), disparity.height(), disparity.channels());
  ElasStats& s = m.stats;
  s = ElasStats{};
  const auto t0 = Clock::now();

  auto t = Clock::now();
  sobel(left, m.du, m.dv);
  descriptor(m.du, m.dv, m.desc_l);
  sobel(right, m.du, m.dv);
  descriptor(m.du, m.dv, m.desc_r);
  s.descriptor_ms = ms_since(t);

  t = Clock::now();
  m.compute_supports();
  s.support_points = static_cast<int>(m.supports.size());
  s.support_ms = ms_since(t);
  if (m.supports.size() < 3) {
    for (int v = 0; v < m.h; ++v) {
      std::fill(disparity.row(v), disparity.row(v) + m.w, kNoDisparity);
    }
    s.total_ms = ms_since(t0);
    return Status::error(
        "ELAS: only %d support points were found: the images are too textureless, do not overlap "
        "or are not rectified (check the pair and --max-disparity)",
        s.support_points);
  }

  t = Clock::now();
  m.triangulate();
  s.triangles_left = static_cast<int>(m.tris_l.size());
  s.triangles_right = static_cast<int>(m.tris_r.size());
  s.triangulation_ms = ms_since(t);

  t = Clock::now();
  if (!m.p.dense) {
    m.build_grid(false, m.grid_l, m.pairs_l);
    m.build_grid(true, m.grid_r, m.pairs_r);
  }
  s.grid_ms = ms_since(t);

  t = Clock::now();
  m.dense_match(false);
  m.dense_match(true);
  s.matching_ms = ms_since(t);

  t = Clock::now();
  m.check_and_remove_small_segments();
  m.interpolate_gaps();
  s.postprocess_ms = ms_since(t);

  t = Clock::now();
  if (m.p.filter_adaptive_mean) {
    m.adaptive_mean();
  }
  if (m.p.filter_median) {
    m.median();
  }
  s.filter_ms = ms_since(t);

  // Sub-pixel offsets apply where the final value is still the pixel's own consistent match (the
  // post-processing runs on integer disparities, as in libelas).
  std::size_t valid = 0;
  for (int v = 0; v < m.h; ++v) {
    valid += static_cast<std::size_t>(compose_row(m.d1.row(v), m.p.subpixel ? m.raw.row(v) : nullptr, m.sub.row(v),
                                                  disparity.row(v), m.w, kNoDisparity));
  }
  s.density = static_cast<double>(valid) / (static_cast<double>(m.w) * static_cast<double>(m.h));
  s.total_ms = ms_since(t0);
  return Status::ok();
}

}  // namespace ts::kernels::stereo
