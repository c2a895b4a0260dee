// ELAS integer kernels: scalar references and Highway SIMD paths (see elas_kernels.hpp).
#include <algorithm>
#include <bit>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <stdexcept>
#include <string>
#include <type_traits>

#include "ts/kernels/dispatch.hpp"
#include "ts/kernels/stereo/elas_kernels.hpp"

#undef HWY_TARGET_INCLUDE
#define HWY_TARGET_INCLUDE "stereo/elas_kernels.cpp"
#include <hwy/foreach_target.h>  // IWYU pragma: keep
#include <hwy/highway.h>

#ifndef TS_KERNELS_ELAS_SHARED_
#define TS_KERNELS_ELAS_SHARED_
// For lambdas on the hot paths that GCC would otherwise call out of line (returning vectors
// through memory).
#define TS_ALWAYS_INLINE __attribute__((always_inline))
namespace ts::kernels::stereo::detail {

inline std::uint8_t sat_u8(int v) { return static_cast<std::uint8_t>(v < 0 ? 0 : v > 255 ? 255 : v); }

// Descriptor byte slots: (dv, du) offsets into the du image (12) then the dv image (4).
struct Slot {
  int dy, dx;
  bool from_dv;
};
inline constexpr Slot kSlots[kDescBytes] = {{-2, 0, false}, {-1, -2, false}, {-1, 0, false}, {-1, 2, false},
                                            {0, -1, false}, {0, 0, false},   {0, 0, false},  {0, 1, false},
                                            {1, -2, false}, {1, 0, false},   {1, 2, false},  {2, 0, false},
                                            {-1, 0, true},  {0, -1, true},   {0, 1, true},   {1, 0, true}};

inline std::uint16_t sad16_scalar(const std::uint8_t* a, const std::uint8_t* b) {
  int s = 0;
  for (int i = 0; i < kDescBytes; ++i) {
    s += std::abs(static_cast<int>(a[i]) - static_cast<int>(b[i]));
  }
  return static_cast<std::uint16_t>(s);
}

// Scalar Sobel of rows [1, h-2], columns [x0, w-2]; used by the reference and as the SIMD tail.
inline void sobel_row_scalar(const std::uint8_t* r0, const std::uint8_t* r1, const std::uint8_t* r2, std::uint8_t* du,
                             std::uint8_t* dv, int x0, int w) {
  for (int u = x0; u < w - 1; ++u) {
    const int s_l = r0[u - 1] + 2 * r1[u - 1] + r2[u - 1];
    const int s_r = r0[u + 1] + 2 * r1[u + 1] + r2[u + 1];
    const int t_l = r0[u - 1] - r2[u - 1];
    const int t_c = r0[u] - r2[u];
    const int t_r = r0[u + 1] - r2[u + 1];
    du[u] = sat_u8(((s_l - s_r) >> 2) + 128);
    dv[u] = sat_u8(((t_l + 2 * t_c + t_r) >> 2) + 128);
  }
}

inline int texture16(const std::uint8_t* d) {
  int t = 0;
  for (int i = 0; i < kDescBytes; ++i) {
    t += std::abs(static_cast<int>(d[i]) - 128);
  }
  return t;
}

// The rows [v0, v1) of column u in the triangle scan (scan_triangle).
inline void scan_column(const TriangleScan& s, int u, int h, int& v0, int& v1) {
  const float fu = static_cast<float>(u);
  const float v_ac = s.av + (fu - s.au) * s.ac;
  const float v_other = fu < s.bu ? s.av + (fu - s.au) * s.ab : s.bv + (fu - s.bu) * s.bc;
  v0 = std::max({static_cast<int>(std::min(v_ac, v_other)), s.v_begin, 0});
  v1 = std::min({static_cast<int>(std::max(v_ac, v_other)), s.v_end, h});
}

// The plane code the scan writes at (u, v).
inline std::int16_t scan_code(const TriangleScan& s, int u, int v) {
  const float x = s.pa * static_cast<float>(u) + s.pb * static_cast<float>(v) + s.pc;
  const auto lim = static_cast<float>(kPlaneClamp);
  return plane_code(static_cast<int>(std::min(std::max(x, -lim), lim)), s.valid);
}

inline void scan_columns_scalar(const TriangleScan& s, const ImageView<std::int16_t>& map) {
  for (int u = s.u_begin; u < s.u_end; ++u) {
    int v0 = 0, v1 = 0;
    scan_column(s, u, map.height(), v0, v1);
    for (int v = v0; v < v1; ++v) {
      map.row(v)[u] = scan_code(s, u, v);
    }
  }
}

// Per-pixel quantities of match_row shared by every path.
struct PixelSetup {
  bool active = false;
  bool plane_valid = false;
  int d_limit = 0, d_plane = 0, band_lo = 0, band_hi = 0;
};

inline PixelSetup pixel_setup(const MatchRowArgs& a, int u) {
  PixelSetup p;
  const std::int16_t code = a.plane_row[u];
  if (code == kNoPlane) {
    return p;
  }
  const std::uint8_t* l = a.own_row + static_cast<std::ptrdiff_t>(u) * kDescBytes;
  p.d_limit = std::min(a.disp_max, a.other_sign > 0 ? u : a.width - 1 - u);
  p.active = p.d_limit >= a.disp_min && !(a.match_texture > 0 && texture16(l) < a.match_texture);
  p.plane_valid = plane_valid(code);
  p.d_plane = plane_disparity(code);
  p.band_lo = std::max(p.d_plane - a.band_radius, a.disp_min);
  p.band_hi = std::min(p.d_plane + a.band_radius, p.d_limit);
  return p;
}

// Writes the winner of pixel u and its sub-pixel offset.
inline void finish_pixel(const MatchRowArgs& a, int u, const PixelSetup& p, int best_d) {
  if (best_d < 0) {
    a.out_row[u] = a.no_match;
    return;
  }
  a.out_row[u] = static_cast<float>(best_d);
  if (a.sub_row == nullptr) {
    return;
  }
  float off = 0.0f;
  if (best_d - 1 >= a.disp_min && best_d + 1 <= p.d_limit) {
    const std::uint8_t* l = a.own_row + static_cast<std::ptrdiff_t>(u) * kDescBytes;
    const std::uint8_t* r = a.other_row + static_cast<std::ptrdiff_t>(u) * kDescBytes;
    const std::ptrdiff_t step = -static_cast<std::ptrdiff_t>(a.other_sign) * kDescBytes;
    const int cm = sad16_scalar(l, r + step * (best_d - 1));
    const int c0 = sad16_scalar(l, r + step * best_d);
    const int cp = sad16_scalar(l, r + step * (best_d + 1));
    const int denom = cm - 2 * c0 + cp;
    if (denom > 0) {
      off = std::clamp(0.5f * static_cast<float>(cm - cp) / static_cast<float>(denom), -0.5f, 0.5f);
    }
  }
  a.sub_row[u] = off;
}

// The specification of one pixel (the reference and the scalar target).
inline void match_pixel(const MatchRowArgs& a, int u) {
  const PixelSetup p = pixel_setup(a, u);
  if (!p.active) {
    a.out_row[u] = a.no_match;
    return;
  }
  const std::uint8_t* l = a.own_row + static_cast<std::ptrdiff_t>(u) * kDescBytes;
  const std::uint8_t* r = a.other_row + static_cast<std::ptrdiff_t>(u) * kDescBytes;
  const std::ptrdiff_t step = -static_cast<std::ptrdiff_t>(a.other_sign) * kDescBytes;
  int best = 10000;
  int best_d = -1;
  auto consider = [&](int d, bool prior) {
    const int c = sad16_scalar(l, r + step * d) + (prior && p.plane_valid ? a.prior[std::abs(d - p.d_plane)] : 0);
    const bool better = c < best;
    best = better ? c : best;
    best_d = better ? d : best_d;
  };
  if (a.dense) {
    for (int d = a.disp_min; d <= p.d_limit; ++d) {
      consider(d, d >= p.band_lo && d <= p.band_hi);
    }
  } else {
    const std::int16_t* cell = a.cells + static_cast<std::ptrdiff_t>(u / a.grid_size) * a.cell_stride;
    for (int k = 1; k <= cell[0] && cell[k] <= p.d_limit; ++k) {
      consider(cell[k], false);
    }
    for (int d = p.band_lo; d <= p.band_hi; ++d) {
      consider(d, true);
    }
  }
  finish_pixel(a, u, p, best_d);
}

// Two-smallest bookkeeping with the tie rule of support_best_run.
struct BestTwo {
  SupportBest r;
  bool ascending;
  void take(std::uint32_t c, int k) {
    const bool better = c < r.best || (c == r.best && r.index >= 0 && (ascending ? k < r.index : k > r.index));
    r.second = better ? std::min(r.second, r.best) : std::min(r.second, c);
    if (better) {
      r.best = c;
      r.index = k;
    }
  }
};

inline std::uint32_t support_cost_scalar(const std::uint8_t* const* left, const std::uint8_t* const* right_at_u,
                                         int d) {
  std::uint32_t c = 0;
  for (int i = 0; i < 4; ++i) {
    c += sad16_scalar(left[i], right_at_u[i] - kDescBytes * d);
  }
  return c;
}

// Consistency support of lattice point (x, y) (support_counts).
inline std::int16_t support_count_pixel(const ImageView<const std::int16_t>& pad, int r, int th, int x, int y) {
  const int c = pad.row(y + r)[x + r];
  if (c < 0) {
    return 0;
  }
  int n = 0;
  for (int dy = 0; dy <= 2 * r; ++dy) {
    const std::int16_t* row = pad.row(y + dy) + x;
    for (int dx = 0; dx <= 2 * r; ++dx) {
      n += row[dx] >= 0 && std::abs(c - row[dx]) <= th ? 1 : 0;
    }
  }
  return static_cast<std::int16_t>(n);
}

inline void check_counts(const ImageView<const std::int16_t>& pad, int r, const ImageView<std::int16_t>& cnt) {
  if (r < 0 || r > 90 || pad.channels() != 1 || cnt.channels() != 1 || pad.width() != cnt.width() + 2 * r ||
      pad.height() != cnt.height() + 2 * r) {
    throw std::invalid_argument("support_counts: the padded lattice must be the count size plus 2 x radius (" +
                                std::to_string(r) + ", at most 90) on each axis, one channel each");
  }
}

// lr_check_row and compose_row, pixel by pixel (the references and the SIMD tails).
inline void lr_check_pixels(float* left, const float* right, int u0, int width, float thr, float invalid) {
  for (int u = u0; u < width; ++u) {
    const float d = left[u];
    if (d < 0) {
      continue;
    }
    const int u2 = static_cast<int>(static_cast<float>(u) - d);
    if (u2 < 0 || u2 >= width || right[u2] < 0 || std::abs(right[u2] - d) > thr) {
      left[u] = invalid;
    }
  }
}

inline int compose_pixels(const float* src, const float* raw, const float* off, float* out, int u0, int width,
                          float no_value) {
  int valid = 0;
  for (int u = u0; u < width; ++u) {
    const bool ok = src[u] >= 0;
    const bool refine = ok && raw != nullptr && raw[u] >= 0 && src[u] == raw[u];
    out[u] = ok ? src[u] + (refine ? off[u] : 0.0f) : no_value;
    valid += ok ? 1 : 0;
  }
  return valid;
}

// interpolate_columns on columns [u0, u1), one column at a time (the reference and the SIMD tail).
inline float gap_value(float a, float b) { return std::abs(a - b) < 3.0f ? 0.5f * (a + b) : std::min(a, b); }

inline void interpolate_columns_scalar(const ImageView<float>& m, int gap_width, bool extrapolate, int u0, int u1) {
  const int h = m.height();
  for (int u = u0; u < u1; ++u) {
    int first = -1, last = -1;
    for (int v = 0; v < h; ++v) {
      const float d = m.row(v)[u];
      if (d < 0) {
        continue;
      }
      if (!extrapolate && last >= 0 && v - last > 1 && v - last - 1 <= gap_width) {
        const float f = gap_value(m.row(last)[u], d);
        for (int k = last + 1; k < v; ++k) {
          m.row(k)[u] = f;
        }
      }
      first = first < 0 ? v : first;
      last = v;
    }
    if (extrapolate && first >= 0) {
      for (int v = 0; v < first; ++v) {
        m.row(v)[u] = m.row(first)[u];
      }
      for (int v = last + 1; v < h; ++v) {
        m.row(v)[u] = m.row(last)[u];
      }
    }
  }
}

// segment_masks_row for pixels [u0, u1) (the reference and the SIMD head and tail).
inline void segment_masks_pixels(const float* row, const float* up, float thr, std::uint64_t* valid,
                                 std::uint64_t* left, std::uint64_t* vert, int u0, int u1) {
  for (int u = u0; u < u1; ++u) {
    const float d = row[u];
    const std::uint64_t bit = std::uint64_t{1} << (u & 63);
    const auto word = static_cast<std::size_t>(u >> 6);
    if (d < 0) {
      continue;
    }
    valid[word] |= bit;
    if (u > 0 && row[u - 1] >= 0 && std::abs(d - row[u - 1]) <= thr) {
      left[word] |= bit;
    }
    if (up != nullptr && up[u] >= 0 && std::abs(d - up[u]) <= thr) {
      vert[word] |= bit;
    }
  }
}

// interpolate_rows on one row (the reference).
inline void interpolate_row_scalar(float* row, int w, int gap_width, bool extrapolate) {
  int first = -1, last = -1;
  for (int u = 0; u < w; ++u) {
    if (row[u] < 0) {
      continue;
    }
    if (!extrapolate && last >= 0 && u - last > 1 && u - last - 1 <= gap_width) {
      std::fill(row + last + 1, row + u, gap_value(row[last], row[u]));
    }
    first = first < 0 ? u : first;
    last = u;
  }
  if (extrapolate && first >= 0) {
    std::fill(row, row + first, row[first]);
    std::fill(row + last + 1, row + w, row[last]);
  }
}

// Filters: the per-pixel specification (the reference, and the SIMD paths' borders and fallbacks).
inline float src_at(const ImageView<const float>& s, int u, int v) { return s.row(v)[u]; }

inline float adaptive_mean_pixel(const ImageView<const float>& s, int u, int v, bool horizontal) {
  const float dc = src_at(s, u, v);
  if (dc < 0.0f) {
    return dc;
  }
  float sw = 0.0f, sd = 0.0f;
  for (int k = -4; k <= 3; ++k) {
    const int x = horizontal ? u + k : u, y = horizontal ? v : v + k;
    if (x < 0 || y < 0 || x >= s.width() || y >= s.height()) {
      continue;
    }
    const float d = src_at(s, x, y);
    const float wt = d >= 0.0f ? std::max(0.0f, 4.0f - std::abs(d - dc)) : 0.0f;
    sw = sw + wt;
    sd = sd + wt * d;
  }
  return sw > 0.0f ? sd / sw : dc;
}

// Knuth's 16-comparator sorting network for 7 values, for scalars and SIMD vectors alike
// (mn / mx: element-wise minimum and maximum).
inline constexpr int kSort7Pairs[16][2] = {{0, 6}, {2, 3}, {4, 5}, {0, 2}, {1, 4}, {3, 6}, {0, 1}, {2, 5},
                                           {3, 4}, {1, 2}, {4, 6}, {2, 3}, {4, 5}, {1, 2}, {3, 4}, {5, 6}};
template <class T, class Min, class Max>
inline void sort7(T* x, Min&& mn, Max&& mx) {
  for (const auto& p : kSort7Pairs) {
    const T a = x[p[0]], b = x[p[1]];
    x[p[0]] = mn(a, b);
    x[p[1]] = mx(a, b);
  }
}

// Median of n <= 7 values: the network for 7, insertion sort otherwise.
inline float median_of(float* x, int n) {
  if (n == 7) {
    sort7(
        x, [](float a, float b) { return std::min(a, b); }, [](float a, float b) { return std::max(a, b); });
    return x[3];
  }
  for (int i = 1; i < n; ++i) {
    for (int j = i; j > 0 && x[j - 1] > x[j]; --j) {
      std::swap(x[j - 1], x[j]);
    }
  }
  return x[n / 2];
}

inline float median_pixel(const ImageView<const float>& s, int u, int v, bool horizontal) {
  const float dc = src_at(s, u, v);
  if (dc < 0.0f) {
    return dc;
  }
  float win[7];
  int n = 0;
  for (int k = -3; k <= 3; ++k) {
    const int x = horizontal ? u + k : u, y = horizontal ? v : v + k;
    if (x >= 0 && y >= 0 && x < s.width() && y < s.height() && src_at(s, x, y) >= 0.0f) {
      win[n++] = src_at(s, x, y);
    }
  }
  return median_of(win, n);
}

inline void check_filter(const ImageView<const float>& src, const ImageView<float>& dst) {
  if (src.width() != dst.width() || src.height() != dst.height() || src.channels() != 1 || dst.channels() != 1 ||
      static_cast<const void*>(src.data()) == static_cast<const void*>(dst.data())) {
    throw std::invalid_argument("ELAS filter: src and dst must be distinct 1-channel maps of one size");
  }
}

inline void check_same(const char* what, int w1, int h1, int c1, int w2, int h2, int c2) {
  if (w1 != w2 || h1 != h2 || c1 != c2) {
    throw std::invalid_argument(std::string(what) + ": views differ (" + std::to_string(w1) + "x" + std::to_string(h1) +
                                "x" + std::to_string(c1) + " vs " + std::to_string(w2) + "x" + std::to_string(h2) +
                                "x" + std::to_string(c2) + ")");
  }
}

}  // namespace ts::kernels::stereo::detail
#endif

HWY_BEFORE_NAMESPACE();
namespace ts::kernels::stereo::HWY_NAMESPACE {
namespace hn = hwy::HWY_NAMESPACE;

// |a - b| of unsigned bytes (Highway 1.0.3 has no integer AbsDiff): psubusb both ways, or.
template <class V>
HWY_INLINE V AbsDiffU8(V a, V b) {
  return hn::Or(hn::SaturatedSub(a, b), hn::SaturatedSub(b, a));
}

static void SobelRows(const std::uint8_t* img, std::ptrdiff_t is, std::uint8_t* du, std::ptrdiff_t dus,
                      std::uint8_t* dv, std::ptrdiff_t dvs, int w, int h) {
  for (int v = 1; v < h - 1; ++v) {
    const std::uint8_t* r0 = img + (v - 1) * is;
    const std::uint8_t* r1 = img + v * is;
    const std::uint8_t* r2 = img + (v + 1) * is;
    std::uint8_t* odu = du + v * dus;
    std::uint8_t* odv = dv + v * dvs;
    int u = 1;
#if HWY_TARGET != HWY_SCALAR
    const hn::ScalableTag<std::int16_t> d16;
    const hn::Rebind<std::uint8_t, decltype(d16)> d8;
    const int n = static_cast<int>(hn::Lanes(d16));
    const auto bias = hn::Set(d16, 128);
    auto load = [&](const std::uint8_t* p) { return hn::PromoteTo(d16, hn::LoadU(d8, p)); };
    for (; u + n + 1 <= w; u += n) {  // loads reach column u + n
      const auto a0 = load(r0 + u - 1), a1 = load(r1 + u - 1), a2 = load(r2 + u - 1);
      const auto c0 = load(r0 + u), c2 = load(r2 + u);
      const auto b0 = load(r0 + u + 1), b1 = load(r1 + u + 1), b2 = load(r2 + u + 1);
      const auto s_l = hn::Add(hn::Add(a0, a2), hn::Add(a1, a1));
      const auto s_r = hn::Add(hn::Add(b0, b2), hn::Add(b1, b1));
      const auto t_l = hn::Sub(a0, a2), t_c = hn::Sub(c0, c2), t_r = hn::Sub(b0, b2);
      const auto gu = hn::Add(hn::ShiftRight<2>(hn::Sub(s_l, s_r)), bias);
      const auto gv = hn::Add(hn::ShiftRight<2>(hn::Add(hn::Add(t_l, t_r), hn::Add(t_c, t_c))), bias);
      hn::StoreU(hn::DemoteTo(d8, gu), d8, odu + u);
      hn::StoreU(hn::DemoteTo(d8, gv), d8, odv + u);
    }
#endif
    detail::sobel_row_scalar(r0, r1, r2, odu, odv, u, w);
  }
}

static void DescriptorRows(const std::uint8_t* du, std::ptrdiff_t dus, const std::uint8_t* dv, std::ptrdiff_t dvs,
                           std::uint8_t* desc, std::ptrdiff_t ds, int w, int h) {
  for (int v = 3; v < h - 3; ++v) {
    std::uint8_t* out = desc + v * ds;
    const std::uint8_t* src[kDescBytes];
    for (int k = 0; k < kDescBytes; ++k) {
      const auto& s = detail::kSlots[k];
      src[k] = (s.from_dv ? dv + (v + s.dy) * dvs : du + (v + s.dy) * dus) + s.dx;
    }
    int u = 3;
#if HWY_TARGET != HWY_SCALAR
    // 16 pixels at a time: load the 16 slots for pixels u..u+15, transpose 16x16 bytes.
    const hn::Full128<std::uint8_t> d8;
    const hn::Full128<std::uint16_t> d16;
    const hn::Full128<std::uint32_t> d32;
    const hn::Full128<std::uint64_t> d64;
    for (; u + 16 <= w - 3; u += 16) {
      hn::Vec<decltype(d8)> s[16];
      for (int k = 0; k < 16; ++k) {
        s[k] = hn::LoadU(d8, src[k] + u);
      }
      hn::Vec<decltype(d8)> a[16];
      for (int k = 0; k < 8; ++k) {  // bytes of slot pairs
        a[2 * k] = hn::InterleaveLower(d8, s[2 * k], s[2 * k + 1]);
        a[2 * k + 1] = hn::InterleaveUpper(d8, s[2 * k], s[2 * k + 1]);
      }
      hn::Vec<decltype(d16)> b[16];
      for (int g = 0; g < 4; ++g) {  // slot quads: a[4g], a[4g+2] (pixels 0-7), a[4g+1], a[4g+3] (8-15)
        const auto lo0 = hn::BitCast(d16, a[4 * g]), lo1 = hn::BitCast(d16, a[4 * g + 2]);
        const auto hi0 = hn::BitCast(d16, a[4 * g + 1]), hi1 = hn::BitCast(d16, a[4 * g + 3]);
        b[4 * g + 0] = hn::InterleaveLower(d16, lo0, lo1);  // pixels 0-3
        b[4 * g + 1] = hn::InterleaveUpper(d16, lo0, lo1);  // pixels 4-7
        b[4 * g + 2] = hn::InterleaveLower(d16, hi0, hi1);  // pixels 8-11
        b[4 * g + 3] = hn::InterleaveUpper(d16, hi0, hi1);  // pixels 12-15
      }
      hn::Vec<decltype(d32)> c[16];
      for (int g = 0; g < 2; ++g) {    // slot octets: quads 2g and 2g+1
        for (int q = 0; q < 4; ++q) {  // pixel quads
          const auto x0 = hn::BitCast(d32, b[(2 * g) * 4 + q]), x1 = hn::BitCast(d32, b[(2 * g + 1) * 4 + q]);
          c[g * 8 + 2 * q] = hn::InterleaveLower(d32, x0, x1);      // pixels 4q, 4q+1
          c[g * 8 + 2 * q + 1] = hn::InterleaveUpper(d32, x0, x1);  // pixels 4q+2, 4q+3
        }
      }
      for (int pp = 0; pp < 8; ++pp) {  // pixel pairs
        const auto y0 = hn::BitCast(d64, c[pp]), y1 = hn::BitCast(d64, c[8 + pp]);
        hn::StoreU(hn::BitCast(d8, hn::InterleaveLower(d64, y0, y1)), d8, out + (u + 2 * pp) * kDescBytes);
        hn::StoreU(hn::BitCast(d8, hn::InterleaveUpper(d64, y0, y1)), d8, out + (u + 2 * pp + 1) * kDescBytes);
      }
    }
#endif
    for (; u < w - 3; ++u) {
      for (int k = 0; k < kDescBytes; ++k) {
        out[u * kDescBytes + k] = src[k][u];
      }
    }
  }
}

#if HWY_TARGET != HWY_SCALAR
// Per 8-byte group the sum of |a - b| (u64 lanes): psadbw on x86, else the portable pair of ops.
#if HWY_ARCH_X86 && HWY_TARGET <= HWY_SSSE3
HWY_INLINE hn::Vec128<std::uint64_t> SadU8(hn::Vec128<std::uint8_t> a, hn::Vec128<std::uint8_t> b) {
  return hn::Vec128<std::uint64_t>{_mm_sad_epu8(a.raw, b.raw)};
}
#if HWY_TARGET <= HWY_AVX2
HWY_INLINE hn::Vec256<std::uint64_t> SadU8(hn::Vec256<std::uint8_t> a, hn::Vec256<std::uint8_t> b) {
  return hn::Vec256<std::uint64_t>{_mm256_sad_epu8(a.raw, b.raw)};
}
#endif
#if HWY_TARGET <= HWY_AVX3
HWY_INLINE hn::Vec512<std::uint64_t> SadU8(hn::Vec512<std::uint8_t> a, hn::Vec512<std::uint8_t> b) {
  return hn::Vec512<std::uint64_t>{_mm512_sad_epu8(a.raw, b.raw)};
}
#endif
#else
template <class V>
HWY_INLINE auto SadU8(V a, V b) {
  return hn::SumsOf8(AbsDiffU8(a, b));
}
#endif

HWY_INLINE int Sad16(const std::uint8_t* x, const std::uint8_t* y) {
  const hn::Full128<std::uint8_t> d8;
  const auto s = SadU8(hn::LoadU(d8, x), hn::LoadU(d8, y));
  return static_cast<int>(hn::GetLane(hn::Add(s, hn::Shuffle01(s))));
}
#endif

#if HWY_TARGET != HWY_SCALAR
// Dense matching works on groups of G = 4 x (16-byte blocks per vector) pixels: the G own
// descriptors are four vectors (vector k holds pixels k B .. k B + B - 1, one per block), and the
// G SADs of one candidate disparity are four psadbw against the four vectors at that disparity,
// packed to one vector of G int32 costs. The packing (two signed-saturating demotions and a
// pairwise add) puts pixel Perm()[j] in lane j; the permutation is measured once by sending pixel
// numbers through the same ops, so it never depends on how a target orders its demotions.
template <class D8>
struct GroupPacker {
  using D32 = hn::Repartition<std::int32_t, D8>;
  using D16 = hn::Repartition<std::int16_t, D8>;
  using V64 = hn::Vec<hn::Repartition<std::uint64_t, D8>>;
  HWY_INLINE hn::Vec<D32> Pack(V64 s0, V64 s1, V64 s2, V64 s3) const {
    const D32 d32;
    const D16 d16;
    const auto ones = hn::Set(d16, 1);
    const auto p01 = hn::ReorderDemote2To(d16, hn::BitCast(d32, s0), hn::BitCast(d32, s1));
    const auto p23 = hn::ReorderDemote2To(d16, hn::BitCast(d32, s2), hn::BitCast(d32, s3));
    const auto p = hn::ReorderDemote2To(d16, hn::BitCast(d32, p01), hn::BitCast(d32, p23));
    // The pair sums per lane need both accumulators: x86's pmaddwd leaves them all in the first,
    // EMU128 (clang's fallback target) puts the odd products in the second.
    auto odd = hn::Zero(d32);
    const auto even = hn::ReorderWidenMulAccumulate(d32, p, ones, hn::Zero(d32), odd);
    return hn::RearrangeToOddPlusEven(even, odd);
  }
  // The packed lanes of label(k, b), the value put in block b of source vector k (k < 4): how
  // Pack orders its inputs on this target, measured rather than assumed.
  template <class Label>
  HWY_INLINE hn::Vec<D32> Lanes(Label&& label) const {
    const hn::Repartition<std::uint64_t, D8> d64;
    const int blocks = static_cast<int>(hn::Lanes(D8())) / 16;
    HWY_ALIGN std::uint64_t id[4][8] = {};  // 2 u64 per block, at most 4 blocks
    for (int k = 0; k < 4; ++k) {
      for (int b = 0; b < blocks; ++b) {
        id[k][2 * b] = static_cast<std::uint64_t>(label(k, b));
      }
    }
    return Pack(hn::Load(d64, id[0]), hn::Load(d64, id[1]), hn::Load(d64, id[2]), hn::Load(d64, id[3]));
  }
};
#endif

static SupportBest SupportBestRun(const std::uint8_t* const* left, const std::uint8_t* const* right_at_u, int d0,
                                  int count, bool ascending) {
  detail::BestTwo bt{{}, ascending};
  int k = 0;
#if HWY_TARGET != HWY_SCALAR
  const hn::ScalableTag<std::uint8_t> d8;
  const hn::Repartition<std::uint64_t, decltype(d8)> d64;
  const hn::Repartition<std::int32_t, decltype(d8)> d32;
  const GroupPacker<decltype(d8)> pk;
  constexpr int kMaxLanes = 16;
  const int per = static_cast<int>(hn::Lanes(d8)) / kDescBytes;  // disparities per vector
  const int G = 4 * per;                                         // disparities per packed step
  const auto l0 = hn::LoadDup128(d8, left[0]), l1 = hn::LoadDup128(d8, left[1]);
  const auto l2 = hn::LoadDup128(d8, left[2]), l3 = hn::LoadDup128(d8, left[3]);
  // Cost of the 4 per-disparity vectors i (run indices k + i per .. k + i per + per - 1; block b
  // holds index k + i per + per - 1 - b, the descriptors lying at decreasing disparity), packed to
  // G int32 lanes. Lane j's run-index offset is measured by packing the offsets themselves.
  auto cost4 = [&](int kk, int i) {
    const std::ptrdiff_t off = -static_cast<std::ptrdiff_t>(kDescBytes) * (d0 + kk + i * per + per - 1);
    auto s = SadU8(l0, hn::LoadU(d8, right_at_u[0] + off));
    s = hn::Add(s, SadU8(l1, hn::LoadU(d8, right_at_u[1] + off)));
    s = hn::Add(s, SadU8(l2, hn::LoadU(d8, right_at_u[2] + off)));
    return hn::Add(s, SadU8(l3, hn::LoadU(d8, right_at_u[3] + off)));
  };
  if (count >= G) {
    const auto lane_k = pk.Lanes([per](int i, int b) { return i * per + per - 1 - b; });
    // Per lane: best, its run index, second best. Within a lane run indices only grow: ties keep
    // the earlier index when ascending, the later one otherwise.
    auto best = hn::Set(d32, 0x7FFFFFFF), second = best, best_k = hn::Set(d32, -1);
    for (; k + G <= count; k += G) {
      const auto c = pk.Pack(cost4(k, 0), cost4(k, 1), cost4(k, 2), cost4(k, 3));
      const auto better = ascending ? hn::Lt(c, best) : hn::Not(hn::Gt(c, best));
      second = hn::IfThenElse(better, hn::Min(second, best), hn::Min(second, c));
      best = hn::Min(best, c);
      best_k = hn::IfThenElse(better, hn::Add(lane_k, hn::Set(d32, k)), best_k);
    }
    // Merge the lanes: the smallest cost, its index by the tie rule among the lanes holding it, and
    // the second smallest of the union (the smallest again if two lanes hold it).
    const auto m_best = hn::MinOfLanes(d32, best);
    const auto at_min = hn::Eq(best, m_best);
    const auto big = hn::Set(d32, 0x7FFFFFFF);
    const int k_best = ascending ? hn::GetLane(hn::MinOfLanes(d32, hn::IfThenElse(at_min, best_k, big)))
                                 : hn::GetLane(hn::MaxOfLanes(d32, hn::IfThenElse(at_min, best_k, hn::Set(d32, -1))));
    const int others = hn::CountTrue(d32, at_min) > 1
                           ? hn::GetLane(m_best)
                           : hn::GetLane(hn::MinOfLanes(d32, hn::IfThenElse(at_min, big, best)));
    bt.r.best = static_cast<std::uint32_t>(hn::GetLane(m_best));
    bt.r.index = k_best;
    bt.r.second = static_cast<std::uint32_t>(std::min(others, hn::GetLane(hn::MinOfLanes(d32, second))));
  }
  for (; k + per <= count; k += per) {  // the rest one vector at a time
    const auto s = cost4(k, 0);
    HWY_ALIGN std::uint64_t c[2 * kMaxLanes / 4];
    hn::Store(hn::Add(s, hn::Shuffle01(s)), d64, c);
    for (int b = 0; b < per; ++b) {
      bt.take(static_cast<std::uint32_t>(c[2 * b]), k + per - 1 - b);
    }
  }
#endif
  for (; k < count; ++k) {
    bt.take(detail::support_cost_scalar(left, right_at_u, d0 + k), k);
  }
  return bt.r;
}

#if HWY_TARGET != HWY_SCALAR

static void MatchRow(const MatchRowArgs& a) {
  const hn::ScalableTag<std::uint8_t> d8;
  const hn::Repartition<std::int32_t, decltype(d8)> d32;
  const hn::Repartition<std::uint32_t, decltype(d8)> du32;
  const hn::Repartition<float, decltype(d8)> df;
  using V32 = hn::Vec<decltype(d32)>;
  const hn::Rebind<std::int16_t, decltype(d32)> d16c;  // the plane codes of a group
  const GroupPacker<decltype(d8)> pk;
  constexpr int kMaxG = 16;
  const int G = static_cast<int>(hn::Lanes(d32));  // pixels per group
  const int B = G / 4;                             // 16-byte blocks per vector
  const std::ptrdiff_t N8 = static_cast<std::ptrdiff_t>(hn::Lanes(d8));
  const std::ptrdiff_t step = -static_cast<std::ptrdiff_t>(a.other_sign) * kDescBytes;
  const std::ptrdiff_t row_bytes = static_cast<std::ptrdiff_t>(a.width) * kDescBytes;

  // Lane j <-> pixel perm[j] of the group: pixel numbers sent through the packing.
  HWY_ALIGN std::int32_t perm[kMaxG], inv[kMaxG];
  hn::Store(pk.Lanes([B](int k, int b) { return k * B + b; }), d32, perm);
  for (int j = 0; j < G; ++j) {
    inv[perm[j]] = j;
  }
  const V32 v_perm = hn::Load(d32, perm);
  const auto to_perm = hn::IndicesFromVec(d32, v_perm);
  const auto to_natural = hn::IndicesFromVec(d32, hn::Load(d32, inv));
  const V32 big = hn::Set(d32, 1 << 20);
  const V32 none = hn::Set(d32, -1);
  const auto v128 = hn::Set(d8, 128);
  // The prior of a candidate at |d - d_plane| = k is table[k + off] with k clamped to r + 1 (outside
  // the band) and off = 0 for a lane with a valid plane, r + 2 without: band candidates get
  // prior[k] inside the band and `big` (invalid) outside; dense candidates prior[k] inside, 0 outside.
  const int r = a.band_radius;
  const bool table_ok = 2 * r + 4 <= G;
  HWY_ALIGN std::int32_t tab_band[kMaxG] = {}, tab_dense[kMaxG] = {};
  if (table_ok) {
    for (int k = 0; k <= r; ++k) {
      tab_band[k] = tab_dense[k] = a.prior[k];
    }
    tab_band[r + 1] = tab_band[2 * r + 3] = 1 << 20;
  }
  const V32 v_tab_band = hn::Load(d32, tab_band), v_tab_dense = hn::Load(d32, tab_dense);
  // The band prior by signed offset k = d - d_plane + r + 1: big at k = 0 and 2r + 2 (outside),
  // prior[|k - r - 1|] between; then the same span without a prior (zeros between).
  const bool signed_tab_ok = 2 * (2 * r + 3) <= G;
  HWY_ALIGN std::int32_t tab_signed[kMaxG] = {};
  if (signed_tab_ok) {
    for (int k = 0; k <= 2 * r + 2; ++k) {
      const bool out = k == 0 || k == 2 * r + 2;
      tab_signed[k] = out ? 1 << 20 : a.prior[std::abs(k - r - 1)];
      tab_signed[2 * r + 3 + k] = out ? 1 << 20 : 0;
    }
  }
  const V32 v_tab_signed = hn::Load(d32, tab_signed);
  const V32 v_r1 = hn::Set(d32, r + 1);
  HWY_ALIGN std::int32_t lane[kMaxG];
  HWY_ALIGN std::int16_t code_buf[kMaxG];
  HWY_ALIGN std::uint8_t own_buf[kMaxG * kDescBytes];

  // A group spans at most two grid cells (non-dense): pixels before `cut` take the first cell's
  // candidates, the others the next cell's. The two sorted lists are merged, each disparity
  // flagged with the cells it belongs to (1 first, 2 next, 3 both), and evaluated once, valid only
  // in the lanes of its cells: each lane still sees its own cell's list in ascending order.
  HWY_ALIGN std::int32_t lim_sel[4 * kMaxG];
  for (int u = a.u_begin, n = 0; u < a.u_end; u += n) {
    int cut = a.u_end;
    if (a.dense) {
      n = std::min(G, a.u_end - u);
    } else {
      const int c0 = u / a.grid_size;
      cut = std::min(a.u_end, (c0 + 1) * a.grid_size);
      n = std::min({G, a.u_end - u, (c0 + 2) * a.grid_size - u});
    }
    const bool inside = u + G <= a.width;  // the group's vectors stay in the row
    // The group's own descriptors and plane codes (copied when the vectors would leave the row).
    const std::uint8_t* own = a.own_row + static_cast<std::ptrdiff_t>(u) * kDescBytes;
    const std::int16_t* codes = a.plane_row + u;
    if (!inside) {
      std::memset(own_buf, 128, sizeof(own_buf));
      std::memcpy(own_buf, own, static_cast<std::size_t>(n) * kDescBytes);
      own = own_buf;
      std::fill(code_buf, code_buf + kMaxG, kNoPlane);
      std::copy(codes, codes + n, code_buf);
      codes = code_buf;
    }
    const V32 code = hn::TableLookupLanes(hn::PromoteTo(d32, hn::LoadU(d16c, codes)), to_perm);
    const auto l0 = hn::LoadU(d8, own), l1 = hn::LoadU(d8, own + N8);
    const auto l2 = hn::LoadU(d8, own + 2 * N8), l3 = hn::LoadU(d8, own + 3 * N8);
    // Per-lane set-up, as pixel_setup does it.
    const V32 upix = hn::Add(hn::Set(d32, u), v_perm);
    const V32 d_limit =
        hn::Min(hn::Set(d32, a.disp_max), a.other_sign > 0 ? upix : hn::Sub(hn::Set(d32, a.width - 1), upix));
    auto active = hn::And(hn::And(hn::Lt(v_perm, hn::Set(d32, n)), hn::Ne(code, hn::Set(d32, kNoPlane))),
                          hn::Not(hn::Lt(d_limit, hn::Set(d32, a.disp_min))));
    if (a.match_texture > 0) {
      const V32 tex = pk.Pack(SadU8(l0, v128), SadU8(l1, v128), SadU8(l2, v128), SadU8(l3, v128));
      active = hn::And(active, hn::Not(hn::Lt(tex, hn::Set(d32, a.match_texture))));
    }
    if (hn::AllFalse(d32, active)) {
      if (inside) {
        hn::BlendedStore(hn::Set(df, a.no_match), hn::FirstN(df, static_cast<std::size_t>(n)), df, a.out_row + u);
      } else {
        std::fill(a.out_row + u, a.out_row + u + n, a.no_match);
      }
      continue;
    }
    const V32 lim = hn::IfThenElse(active, d_limit, none);
    // The plane disparity and the prior's validity (inactive lanes: kNoPlane, far below every band).
    const V32 d_plane = hn::ShiftRight<1>(code);
    const auto pvalid = hn::Ne(hn::And(code, hn::Set(d32, 1)), hn::Zero(d32));
    const V32 v_off = hn::IfThenZeroElse(pvalid, hn::Set(d32, r + 2));
    const int d_max = hn::GetLane(hn::MaxOfLanes(d32, lim));
    const V32 band_lo = hn::Max(hn::Sub(d_plane, hn::Set(d32, r)), hn::Set(d32, a.disp_min));
    const V32 band_hi = hn::Min(hn::Add(d_plane, hn::Set(d32, r)), d_limit);
    const int lo_min = hn::GetLane(hn::MinOfLanes(d32, hn::IfThenElse(active, band_lo, big)));
    const int hi_max = hn::GetLane(hn::MaxOfLanes(d32, hn::IfThenElse(active, band_hi, none)));

    const std::uint8_t* r_base = a.other_row + static_cast<std::ptrdiff_t>(u) * kDescBytes;
    auto sad_at = [&](int d) -> V32 {
      const std::uint8_t* q = r_base + step * d;
      const std::ptrdiff_t off = q - a.other_row;
      if (off >= 0 && off + 4 * N8 <= row_bytes) {
        return pk.Pack(SadU8(l0, hn::LoadU(d8, q)), SadU8(l1, hn::LoadU(d8, q + N8)),
                       SadU8(l2, hn::LoadU(d8, q + 2 * N8)), SadU8(l3, hn::LoadU(d8, q + 3 * N8)));
      }
      // The group's descriptors at d leave the row: lane by lane (lanes outside are invalid anyway).
      for (int j = 0; j < G; ++j) {
        const std::ptrdiff_t o = off + static_cast<std::ptrdiff_t>(perm[j]) * kDescBytes;
        lane[j] = perm[j] < n && o >= 0 && o + kDescBytes <= row_bytes
                      ? Sad16(own + static_cast<std::ptrdiff_t>(perm[j]) * kDescBytes, a.other_row + o)
                      : 0;
      }
      return hn::Load(d32, lane);
    };
    V32 best = hn::Set(d32, 10000);
    V32 best_d = none;
    // The pure SADs at best_d - 1, best_d, best_d + 1 for the sub-pixel parabola, where the band
    // pass saw them (winners in [cap_lo, cap_hi]).
    V32 cm = hn::Zero(d32), c0 = cm, cp = cm;
    int cap_lo = 1, cap_hi = 0;
    // prior: 0 none (cell candidates), 1 band, 2 dense.
    // lane_lim: the lanes' d_limit where the candidate applies, -1 elsewhere.
    auto consider = [&](int d, int prior, const V32 lane_lim) {
      V32 cost = sad_at(d);
      const V32 vd = hn::Set(d32, d);
      if (prior != 0) {
        const V32 delta =
            hn::BitCast(d32, hn::Min(hn::BitCast(du32, hn::Abs(hn::Sub(vd, d_plane))), hn::BitCast(du32, v_r1)));
        if (table_ok) {
          const auto idx = hn::IndicesFromVec(d32, hn::Add(delta, v_off));
          cost = hn::Add(cost, hn::TableLookupLanes(prior == 1 ? v_tab_band : v_tab_dense, idx));
        } else {
          V32 add = hn::IfThenElseZero(hn::Eq(delta, v_r1), prior == 1 ? big : hn::Zero(d32));
          for (int k = 0; k <= r; ++k) {
            add = hn::IfThenElse(hn::And(pvalid, hn::Eq(delta, hn::Set(d32, k))), hn::Set(d32, a.prior[k]), add);
          }
          cost = hn::Add(cost, add);
        }
      }
      cost = hn::IfThenElse(hn::Gt(vd, lane_lim), big, cost);
      const auto better = hn::Lt(cost, best);
      best = hn::Min(cost, best);
      best_d = hn::IfThenElse(better, vd, best_d);
    };
    if (a.dense) {
      for (int d = a.disp_min; d <= d_max; ++d) {
        consider(d, 2, lim);
      }
    } else {
      const auto first = hn::Lt(upix, hn::Set(d32, cut));
      hn::Store(hn::IfThenElse(first, lim, none), d32, lim_sel + G);
      hn::Store(hn::IfThenElse(first, none, lim), d32, lim_sel + 2 * G);
      hn::Store(lim, d32, lim_sel + 3 * G);
      const int cell0 = u / a.grid_size;
      const std::int16_t* ca = a.cells + static_cast<std::ptrdiff_t>(cell0) * a.cell_stride;
      const std::int16_t* cp2 = a.pairs + static_cast<std::ptrdiff_t>(cell0) * a.pair_stride;
      const int na = ca[0], np = cp2[0];
      const bool single = u + n <= cut;
      // Whole groups whose every lane can take every candidate up to `top` (all in one cell for
      // the cell list) skip the per-lane limits: inactive lanes are not written anyway, and every
      // read stays in the row.
      const int lim_lo = std::min(a.disp_max, a.other_sign > 0 ? u : a.width - u - G);
      const bool whole = inside && n == G;
      auto sad_in = [&](int d) TS_ALWAYS_INLINE -> V32 {
        const std::uint8_t* q = r_base + step * d;
        return pk.Pack(SadU8(l0, hn::LoadU(d8, q)), SadU8(l1, hn::LoadU(d8, q + N8)),
                       SadU8(l2, hn::LoadU(d8, q + 2 * N8)), SadU8(l3, hn::LoadU(d8, q + 3 * N8)));
      };
      auto take = [&](int d, V32 cost) {
        const V32 vd = hn::Set(d32, d);
        const auto better = hn::Lt(cost, best);
        best = hn::Min(cost, best);
        best_d = hn::IfThenElse(better, vd, best_d);
      };
      constexpr int kDMask = (1 << kPairFlagShift) - 1;
      if (whole && lim_lo >= d_max) {
        if (single) {
          for (int i = 1; i <= na && ca[i] <= d_max; ++i) {
            take(ca[i], sad_in(ca[i]));
          }
        } else {
          // Two cells: each disparity only in the lanes of the cells whose list holds it.
          for (int i = 1; i <= np; ++i) {
            const int e = cp2[i], d = e & kDMask;
            if (d > d_max) {
              break;
            }
            const V32 lane_lim = hn::Load(d32, lim_sel + (e >> kPairFlagShift) * G);
            take(d, hn::IfThenElse(hn::Gt(hn::Set(d32, d), lane_lim), big, sad_in(d)));
          }
        }
      } else if (single) {
        for (int i = 1; i <= na && ca[i] <= d_max; ++i) {
          consider(ca[i], 0, lim);
        }
      } else {
        for (int i = 1; i <= np; ++i) {
          const int e = cp2[i], d = e & kDMask;
          if (d > d_max) {
            break;
          }
          consider(d, 0, hn::Load(d32, lim_sel + (e >> kPairFlagShift) * G));
        }
      }
      if (whole && lim_lo >= hi_max && signed_tab_ok) {
        // dd = d - d_plane + r + 1 (+ 2r + 3 without a prior) indexes the signed table.
        const V32 base = hn::IfThenZeroElse(pvalid, hn::Set(d32, 2 * r + 3));
        const V32 top = hn::Add(base, hn::Set(d32, 2 * r + 2));
        V32 dd = hn::Add(hn::Sub(hn::Set(d32, lo_min + r + 1), d_plane), base);
        const V32 one = hn::Set(d32, 1);
        auto band = [&](auto capture) TS_ALWAYS_INLINE {
          V32 prev = hn::Zero(d32);  // the pure SADs at d - 1
          for (int d = lo_min; d <= hi_max; ++d) {
            const auto idx = hn::IndicesFromVec(d32, hn::Min(hn::Max(dd, base), top));
            const V32 sad = sad_in(d);
            const V32 vd = hn::Set(d32, d);
            const auto better = hn::Lt(hn::Add(sad, hn::TableLookupLanes(v_tab_signed, idx)), best);
            best = hn::IfThenElse(better, hn::Add(sad, hn::TableLookupLanes(v_tab_signed, idx)), best);
            best_d = hn::IfThenElse(better, vd, best_d);
            if constexpr (decltype(capture)::value) {
              // Every lane sees every d of the span: the three SADs of the lane's current winner.
              c0 = hn::IfThenElse(hn::Eq(best_d, vd), sad, c0);
              cm = hn::IfThenElse(better, prev, hn::IfThenElse(hn::Eq(best_d, hn::Add(vd, one)), sad, cm));
              cp = hn::IfThenElse(hn::Eq(best_d, hn::Sub(vd, one)), sad, cp);
              prev = sad;
            }
            dd = hn::Add(dd, one);
          }
        };
        if (a.sub_row != nullptr) {
          band(std::true_type{});
          cap_lo = lo_min + 1;  // winners in [cap_lo, cap_hi] have all three SADs
          cap_hi = hi_max - 1;
        } else {
          band(std::false_type{});
        }
      } else {
        for (int d = lo_min; d <= hi_max; ++d) {
          consider(d, 1, lim);
        }
      }
    }
    const auto written = hn::And(active, hn::Not(hn::Lt(best_d, hn::Zero(d32))));
    auto sub = hn::Zero(df);
    if (a.sub_row != nullptr) {
      // The parabola through the pure SADs at best_d - 1, best_d, best_d + 1: one pass over the
      // disparities the group's winners span picks each lane's three costs.
      const V32 bm = hn::Sub(best_d, hn::Set(d32, 1)), bp = hn::Add(best_d, hn::Set(d32, 1));
      const auto ok =
          hn::And(written, hn::And(hn::Not(hn::Lt(bm, hn::Set(d32, a.disp_min))), hn::Not(hn::Gt(bp, lim))));
      // Lanes whose three SADs the band did not see take one pass over the span of their winners.
      const auto need = hn::AndNot(
          hn::And(hn::Not(hn::Lt(best_d, hn::Set(d32, cap_lo))), hn::Not(hn::Gt(best_d, hn::Set(d32, cap_hi)))), ok);
      if (!hn::AllFalse(d32, need)) {
        const int s_lo = hn::GetLane(hn::MinOfLanes(d32, hn::IfThenElse(need, bm, big)));
        const int s_hi = hn::GetLane(hn::MaxOfLanes(d32, hn::IfThenElse(need, bp, none)));
        for (int d = s_lo; d <= s_hi; ++d) {
          const V32 s = sad_at(d);
          const V32 vd = hn::Set(d32, d);
          cm = hn::IfThenElse(hn::Eq(bm, vd), s, cm);
          c0 = hn::IfThenElse(hn::Eq(best_d, vd), s, c0);
          cp = hn::IfThenElse(hn::Eq(bp, vd), s, cp);
        }
      }
      if (!hn::AllFalse(d32, ok)) {
        const V32 denom = hn::Add(hn::Sub(cm, hn::Add(c0, c0)), cp);
        const auto convex = hn::And(ok, hn::Gt(denom, hn::Zero(d32)));
        const auto num = hn::Mul(hn::Set(df, 0.5f), hn::ConvertTo(df, hn::Sub(cm, cp)));
        const auto q = hn::Div(num, hn::ConvertTo(df, hn::IfThenElse(convex, denom, hn::Set(d32, 1))));
        sub =
            hn::IfThenElseZero(hn::RebindMask(df, convex), hn::Min(hn::Max(q, hn::Set(df, -0.5f)), hn::Set(df, 0.5f)));
      }
    }
    // Back to pixel order; written pixels only.
    const auto w_nat =
        hn::RebindMask(df, hn::MaskFromVec(hn::TableLookupLanes(hn::VecFromMask(d32, written), to_natural)));
    const auto d_nat = hn::ConvertTo(df, hn::TableLookupLanes(best_d, to_natural));
    const auto s_nat = hn::BitCast(df, hn::TableLookupLanes(hn::BitCast(d32, sub), to_natural));
    if (inside) {
      hn::BlendedStore(hn::IfThenElse(w_nat, d_nat, hn::Set(df, a.no_match)),
                       hn::FirstN(df, static_cast<std::size_t>(n)), df, a.out_row + u);
      if (a.sub_row != nullptr) {
        hn::BlendedStore(s_nat, w_nat, df, a.sub_row + u);
      }
    } else {
      HWY_ALIGN float dv[kMaxG], sv[kMaxG];
      HWY_ALIGN std::int32_t wv[kMaxG];
      hn::Store(d_nat, df, dv);
      hn::Store(s_nat, df, sv);
      hn::Store(hn::VecFromMask(d32, hn::RebindMask(d32, w_nat)), d32, wv);
      for (int i = 0; i < n; ++i) {
        a.out_row[u + i] = wv[i] != 0 ? dv[i] : a.no_match;
        if (wv[i] != 0 && a.sub_row != nullptr) {
          a.sub_row[u + i] = sv[i];
        }
      }
    }
  }
}
#else
static void MatchRow(const MatchRowArgs& a) {
  for (int u = a.u_begin; u < a.u_end; ++u) {
    detail::match_pixel(a, u);
  }
}
#endif

static void ScanTriangle(const TriangleScan& s, const ImageView<std::int16_t>& map) {
#if HWY_TARGET != HWY_SCALAR
  // L columns at a time: their row ranges as vectors, then each row of the chunk's span as one
  // masked store (rows instead of libelas's column walks, the same pixels).
  const hn::ScalableTag<float> df;
  const hn::RebindToSigned<decltype(df)> d32;
  const hn::Rebind<std::int16_t, decltype(d32)> d16;
  const int L = static_cast<int>(hn::Lanes(d32));
  const auto iota = hn::Iota(d32, 0);
  const auto au = hn::Set(df, s.au), av = hn::Set(df, s.av), bu = hn::Set(df, s.bu), bv = hn::Set(df, s.bv);
  const auto ac = hn::Set(df, s.ac), ab = hn::Set(df, s.ab), bc = hn::Set(df, s.bc);
  // The plane code per row: (pa fu + pb fv) + pc, clamped, truncated, shifted, or'ed with valid,
  // narrowed to 16 bits.
  const auto pc = hn::Set(df, s.pc);
  const auto lim_hi = hn::Set(df, static_cast<float>(kPlaneClamp)), lim_lo = hn::Neg(lim_hi);
  const auto valid = hn::Set(d32, s.valid ? 1 : 0);
  const int lo = std::max(s.v_begin, 0), hi = std::min(s.v_end, map.height());
  const auto vlo = hn::Set(d32, lo), vh = hn::Set(d32, hi);
  for (int u = s.u_begin; u < s.u_end; u += L) {
    const auto ui = hn::Add(hn::Set(d32, u), iota);
    const auto fu = hn::ConvertTo(df, ui);
    const auto v_ac = hn::Add(av, hn::Mul(hn::Sub(fu, au), ac));
    const auto v_ab = hn::Add(av, hn::Mul(hn::Sub(fu, au), ab));
    const auto v_bc = hn::Add(bv, hn::Mul(hn::Sub(fu, bu), bc));
    const auto v_other = hn::IfThenElse(hn::Lt(fu, bu), v_ab, v_bc);
    const auto in = hn::Lt(ui, hn::Set(d32, s.u_end));
    const auto v0 = hn::IfThenElse(in, hn::Max(hn::ConvertTo(d32, hn::Min(v_ac, v_other)), vlo), vh);
    const auto v1 = hn::IfThenElseZero(in, hn::Min(hn::ConvertTo(d32, hn::Max(v_ac, v_other)), vh));
    const auto pau = hn::Mul(hn::Set(df, s.pa), fu);
    // The row range in 16 bits, as the codes are stored (rows below 32768: Image sizes are int).
    const auto v0s = hn::DemoteTo(d16, v0), v1s = hn::DemoteTo(d16, v1);
    // The rows of the bound, not the chunk's own span (its reductions cost more than the few
    // masked-out rows of the bound's margin).
    for (int v = lo; v < hi; ++v) {
      const auto vv = hn::Set(d16, static_cast<std::int16_t>(v));
      const auto x = hn::Add(hn::Add(pau, hn::Set(df, s.pb * static_cast<float>(v))), pc);
      const auto code = hn::Or(hn::ShiftLeft<1>(hn::ConvertTo(d32, hn::Min(hn::Max(x, lim_lo), lim_hi))), valid);
      hn::BlendedStore(hn::DemoteTo(d16, code), hn::And(hn::Not(hn::Gt(v0s, vv)), hn::Lt(vv, v1s)), d16,
                       map.row(v) + u);
    }
  }
#else
  detail::scan_columns_scalar(s, map);
#endif
}

static void ScanTriangles(std::span<const TriangleScan> tris, const ImageView<std::int16_t>& map) {
  for (const TriangleScan& s : tris) {
    ScanTriangle(s, map);
  }
}

static void SupportCounts(const ImageView<const std::int16_t>& pad, int r, int th, const ImageView<std::int16_t>& cnt) {
  const int w = cnt.width(), h = cnt.height();
  int x_vec = 0;
#if HWY_TARGET != HWY_SCALAR
  const hn::ScalableTag<std::int16_t> d;
  const int N = static_cast<int>(hn::Lanes(d));
  const auto zero = hn::Zero(d);
  const auto v_th = hn::Set(d, static_cast<std::int16_t>(std::clamp(th, -1, 32767)));
  // A row's last partial vector is taken as the vector ending at its last point (the counts are
  // a pure function of the position, so the overlap rewrites the same values).
  x_vec = w >= N ? w : 0;
  for (int y = 0; y < h; ++y) {
    for (int xs = 0; xs < x_vec; xs += N) {
      const int x = std::min(xs, w - N);
      const auto c = hn::LoadU(d, pad.row(y + r) + x + r);
      auto acc = zero;
      for (int dy = 0; dy <= 2 * r; ++dy) {
        const std::int16_t* row = pad.row(y + dy) + x;
        for (int dx = 0; dx <= 2 * r; ++dx) {
          const auto n = hn::LoadU(d, row + dx);
          const auto ok = hn::And(hn::Not(hn::Lt(n, zero)), hn::Not(hn::Gt(hn::Abs(hn::Sub(c, n)), v_th)));
          acc = hn::Sub(acc, hn::VecFromMask(d, ok));
        }
      }
      hn::StoreU(hn::IfThenZeroElse(hn::Lt(c, zero), acc), d, cnt.row(y) + x);
    }
  }
#endif
  for (int y = 0; y < h; ++y) {
    for (int x = x_vec; x < w; ++x) {
      cnt.row(y)[x] = detail::support_count_pixel(pad, r, th, x, y);
    }
  }
}

static void LrCheckRow(float* left, const float* right, int width, float thr, float invalid) {
  int u = 0;
#if HWY_TARGET != HWY_SCALAR
  const hn::ScalableTag<float> df;
  const hn::RebindToSigned<decltype(df)> di;
  const int N = static_cast<int>(hn::Lanes(df));
  const auto zero = hn::Zero(df);
  const auto v_thr = hn::Set(df, thr), v_inv = hn::Set(df, invalid);
  const auto v_w = hn::Set(di, width);
  const auto iota = hn::Iota(df, 0.0f);
  for (; u + N <= width; u += N) {
    const auto d = hn::LoadU(df, left + u);
    const auto valid = hn::Not(hn::Lt(d, zero));
    if (hn::AllFalse(df, valid)) {
      continue;
    }
    const auto u2 = hn::ConvertTo(di, hn::Sub(hn::Add(hn::Set(df, static_cast<float>(u)), iota), d));
    const auto in = hn::And(valid, hn::RebindMask(df, hn::And(hn::Not(hn::Lt(u2, hn::Zero(di))), hn::Lt(u2, v_w))));
#if HWY_TARGET <= HWY_AVX3
    // Disparities vary little along a row: the 32 right pixels around the middle lane's match hold
    // every lane's in most vectors, and one two-table permute replaces the gather.
    const float d_mid = left[u + N / 2];
    const int base = u - static_cast<int>(d_mid) - 8;
    if (d_mid >= 0.0f && base >= 0 && base + 2 * N <= width) {
      const auto idx = hn::Sub(u2, hn::Set(di, base));
      const auto fits =
          hn::RebindMask(df, hn::And(hn::Not(hn::Lt(idx, hn::Zero(di))), hn::Lt(idx, hn::Set(di, 2 * N))));
      if (hn::AllTrue(df, hn::Or(fits, hn::Not(in)))) {
        const auto r = hn::Vec512<float>{
            _mm512_permutex2var_ps(hn::LoadU(df, right + base).raw, idx.raw, hn::LoadU(df, right + base + N).raw)};
        const auto ok = hn::And(in, hn::And(hn::Not(hn::Lt(r, zero)), hn::Not(hn::Gt(hn::Abs(hn::Sub(r, d)), v_thr))));
        hn::StoreU(hn::IfThenElse(hn::AndNot(ok, valid), v_inv, d), df, left + u);
        continue;
      }
    }
#endif
    const auto r = hn::GatherIndex(df, right, hn::IfThenElseZero(hn::RebindMask(di, in), u2));
    const auto ok = hn::And(in, hn::And(hn::Not(hn::Lt(r, zero)), hn::Not(hn::Gt(hn::Abs(hn::Sub(r, d)), v_thr))));
    hn::StoreU(hn::IfThenElse(hn::AndNot(ok, valid), v_inv, d), df, left + u);
  }
#endif
  detail::lr_check_pixels(left, right, u, width, thr, invalid);
}

static int ComposeRow(const float* src, const float* raw, const float* off, float* out, int width, float no_value) {
  int u = 0, valid = 0;
#if HWY_TARGET != HWY_SCALAR
  const hn::ScalableTag<float> df;
  const int N = static_cast<int>(hn::Lanes(df));
  const auto zero = hn::Zero(df);
  const auto none = hn::Set(df, no_value);
  for (; u + N <= width; u += N) {
    const auto s = hn::LoadU(df, src + u);
    const auto ok = hn::Not(hn::Lt(s, zero));
    auto v = s;
    if (raw != nullptr) {
      const auto r = hn::LoadU(df, raw + u);
      const auto refine = hn::And(ok, hn::And(hn::Not(hn::Lt(r, zero)), hn::Eq(s, r)));
      v = hn::Add(s, hn::IfThenElseZero(refine, hn::LoadU(df, off + u)));
    }
    hn::StoreU(hn::IfThenElse(ok, v, none), df, out + u);
    valid += static_cast<int>(hn::CountTrue(df, ok));
  }
#endif
  return valid + detail::compose_pixels(src, raw, off, out, u, width, no_value);
}

// Lanes are columns: the rows are walked top to bottom with each column's last valid row and
// value in vectors; the rare gap fills are written column by column.
static void InterpolateColumns(const ImageView<float>& m, int gap_width, bool extrapolate) {
  const int w = m.width();
  int u = 0;
#if HWY_TARGET != HWY_SCALAR
  const int h = m.height();
  const hn::ScalableTag<float> df;
  const hn::RebindToSigned<decltype(df)> di;
  constexpr int kMaxN = 16;
  const int N = static_cast<int>(hn::Lanes(df));
  const auto zero = hn::Zero(df);
  const auto none = hn::Set(di, -1);
  for (; u + N <= w; u += N) {
    auto last = none, first = none;
    auto last_val = zero, first_val = zero;
    for (int v = 0; v < h; ++v) {
      const auto d = hn::LoadU(df, m.row(v) + u);
      const auto valid = hn::RebindMask(di, hn::Not(hn::Lt(d, zero)));
      const auto vv = hn::Set(di, v);
      if (!extrapolate) {
        const auto gap = hn::Sub(hn::Sub(vv, last), hn::Set(di, 1));
        const auto fill = hn::And(hn::And(valid, hn::Not(hn::Lt(last, hn::Zero(di)))),
                                  hn::And(hn::Gt(gap, hn::Zero(di)), hn::Not(hn::Gt(gap, hn::Set(di, gap_width)))));
        if (!hn::AllFalse(di, fill)) {
          HWY_ALIGN std::int32_t lf[kMaxN], lr[kMaxN];
          HWY_ALIGN float la[kMaxN], lb[kMaxN];
          hn::Store(hn::VecFromMask(di, fill), di, lf);
          hn::Store(last, di, lr);
          hn::Store(last_val, df, la);
          hn::Store(d, df, lb);
          for (int i = 0; i < N; ++i) {
            if (lf[i] != 0) {
              const float f = detail::gap_value(la[i], lb[i]);
              for (int k = lr[i] + 1; k < v; ++k) {
                m.row(k)[u + i] = f;
              }
            }
          }
        }
      }
      first_val = hn::IfThenElse(hn::RebindMask(df, hn::And(valid, hn::Lt(first, hn::Zero(di)))), d, first_val);
      first = hn::IfThenElse(hn::And(valid, hn::Lt(first, hn::Zero(di))), vv, first);
      last = hn::IfThenElse(valid, vv, last);
      last_val = hn::IfThenElse(hn::RebindMask(df, valid), d, last_val);
    }
    if (extrapolate) {
      const auto has = hn::Not(hn::Lt(first, hn::Zero(di)));
      for (int v = 0; v < h; ++v) {
        float* row = m.row(v) + u;
        const auto vv = hn::Set(di, v);
        const auto above = hn::RebindMask(df, hn::And(has, hn::Lt(vv, first)));
        const auto below = hn::RebindMask(df, hn::And(has, hn::Gt(vv, last)));
        hn::StoreU(hn::IfThenElse(above, first_val, hn::IfThenElse(below, last_val, hn::LoadU(df, row))), df, row);
      }
    }
  }
#endif
  detail::interpolate_columns_scalar(m, gap_width, extrapolate, u, w);
}

static void SegmentMasksRow(const float* row, const float* up, int width, float thr, std::uint64_t* valid,
                            std::uint64_t* left, std::uint64_t* vert) {
  const int words = (width + 63) / 64;
  std::fill(valid, valid + words, 0);
  std::fill(left, left + words, 0);
  std::fill(vert, vert + words, 0);
  int u = 0;
#if HWY_TARGET != HWY_SCALAR
  const hn::ScalableTag<float> df;
  const int N = static_cast<int>(hn::Lanes(df));  // 4, 8 or 16: chunks never straddle a word
  const auto zero = hn::Zero(df), v_thr = hn::Set(df, thr);
  auto put = [&](std::uint64_t* m, const auto mask) {
    std::uint8_t bytes[8] = {};
    hn::StoreMaskBits(df, mask, bytes);
    std::uint64_t bits = 0;
    std::memcpy(&bits, bytes, sizeof(bits));
    m[u >> 6] |= (bits & ((std::uint64_t{1} << N) - 1)) << (u & 63);
  };
  if (width >= 2 * N) {
    detail::segment_masks_pixels(row, up, thr, valid, left, vert, 0, N);  // the first chunk has no row[-1]
    for (u = N; u + N <= width; u += N) {
      const auto d = hn::LoadU(df, row + u);
      const auto ok = hn::Not(hn::Lt(d, zero));
      const auto l = hn::LoadU(df, row + u - 1);
      put(valid, ok);
      put(left, hn::And(ok, hn::And(hn::Not(hn::Lt(l, zero)), hn::Not(hn::Gt(hn::Abs(hn::Sub(d, l)), v_thr)))));
      if (up != nullptr) {
        const auto a = hn::LoadU(df, up + u);
        put(vert, hn::And(ok, hn::And(hn::Not(hn::Lt(a, zero)), hn::Not(hn::Gt(hn::Abs(hn::Sub(d, a)), v_thr)))));
      }
    }
  }
#endif
  detail::segment_masks_pixels(row, up, thr, valid, left, vert, u, width);
}

// Rows: the validity of a row as bits (one compare per vector), then its gaps by bit scans.
static void InterpolateRows(const ImageView<float>& m, int gap_width, bool extrapolate) {
  const int w = m.width(), h = m.height();
#if HWY_TARGET == HWY_SCALAR
  for (int v = 0; v < h; ++v) {
    detail::interpolate_row_scalar(m.row(v), w, gap_width, extrapolate);
  }
#else
  const hn::ScalableTag<float> df;
  const int N = static_cast<int>(hn::Lanes(df));
  const auto zero = hn::Zero(df);
  constexpr int kMaxWords = 512;  // rows up to 32768 pixels
  const int words = (w + 63) / 64;
  std::uint64_t bits[kMaxWords];                                                 // bit u: row[u] is valid
  auto next = [&](int from, bool set) { return next_bit(bits, w, from, set); };  // valid / invalid pixel
  for (int v = 0; v < h; ++v) {
    float* row = m.row(v);
    std::fill(bits, bits + words, 0);
    int u = 0;
    for (; u + N <= w; u += N) {
      std::uint8_t b[8] = {};
      hn::StoreMaskBits(df, hn::Not(hn::Lt(hn::LoadU(df, row + u), zero)), b);
      std::uint64_t x = 0;
      std::memcpy(&x, b, sizeof(x));
      bits[u >> 6] |= (x & ((std::uint64_t{1} << N) - 1)) << (u & 63);
    }
    for (; u < w; ++u) {
      bits[u >> 6] |= row[u] >= 0 ? std::uint64_t{1} << (u & 63) : 0;
    }
    const int first = next(0, true);
    if (first >= w) {
      continue;
    }
    if (extrapolate) {
      int last = w - 1;
      while (row[last] < 0) {
        --last;
      }
      std::fill(row, row + first, row[first]);
      std::fill(row + last + 1, row + w, row[last]);
      continue;
    }
    for (int a = next(first, false); a < w;) {  // a: first invalid pixel of a gap, after a valid one
      const int b = next(a, true);
      if (b >= w) {
        break;
      }
      if (b - a <= gap_width) {
        std::fill(row + a, row + b, detail::gap_value(row[a - 1], row[b]));
      }
      a = next(b, false);
    }
  }
#endif
}

static void AdaptiveMeanPass(const ImageView<const float>& src, const ImageView<float>& dst, bool horizontal) {
  const int w = src.width(), h = src.height();
  for (int v = 0; v < h; ++v) {
    float* out = dst.row(v);
    int u = 0;
#if HWY_TARGET != HWY_SCALAR
    const bool rows_ok = horizontal || (v >= 4 && v + 3 < h);
    if (rows_ok) {
      const hn::ScalableTag<float> df;
      const int n = static_cast<int>(hn::Lanes(df));
      const int u_lo = horizontal ? 4 : 0, u_hi = horizontal ? w - 3 : w;  // window inside the image
      for (; u < u_lo; ++u) {
        out[u] = detail::adaptive_mean_pixel(src, u, v, horizontal);
      }
      const auto zero = hn::Zero(df), four = hn::Set(df, 4.0f);
      const float* c = src.row(v);
      for (; u + n <= u_hi; u += n) {
        const auto dc = hn::LoadU(df, c + u);
        auto sw = zero, sd = zero;
        for (int k = -4; k <= 3; ++k) {
          const auto d = horizontal ? hn::LoadU(df, c + u + k) : hn::LoadU(df, src.row(v + k) + u);
          const auto wt = hn::IfThenElse(hn::Ge(d, zero), hn::Max(zero, hn::Sub(four, hn::Abs(hn::Sub(d, dc)))), zero);
          sw = hn::Add(sw, wt);
          sd = hn::Add(sd, hn::Mul(wt, d));
        }
        const auto mean = hn::IfThenElse(hn::Gt(sw, zero), hn::Div(sd, sw), dc);
        hn::StoreU(hn::IfThenElse(hn::Lt(dc, zero), dc, mean), df, out + u);
      }
    }
#endif
    for (; u < w; ++u) {
      out[u] = detail::adaptive_mean_pixel(src, u, v, horizontal);
    }
  }
}

static void MedianPass(const ImageView<const float>& src, const ImageView<float>& dst, bool horizontal) {
  const int w = src.width(), h = src.height();
  for (int v = 0; v < h; ++v) {
    float* out = dst.row(v);
    int u = 0;
#if HWY_TARGET != HWY_SCALAR
    const bool rows_ok = horizontal || (v >= 3 && v + 3 < h);
    if (rows_ok) {
      const hn::ScalableTag<float> df;
      const int n = static_cast<int>(hn::Lanes(df));
      const int u_lo = horizontal ? 3 : 0, u_hi = horizontal ? w - 3 : w;
      for (; u < u_lo; ++u) {
        out[u] = detail::median_pixel(src, u, v, horizontal);
      }
      const auto zero = hn::Zero(df);
      const float* c = src.row(v);
      for (; u + n <= u_hi; u += n) {
        hn::Vec<decltype(df)> x[7];
        auto all = hn::Ge(hn::LoadU(df, c + u), zero);
        for (int k = -3; k <= 3; ++k) {
          x[k + 3] = horizontal ? hn::LoadU(df, c + u + k) : hn::LoadU(df, src.row(v + k) + u);
          all = hn::And(all, hn::Ge(x[k + 3], zero));
        }
        if (!hn::AllTrue(df, all)) {  // holes or invalid centres: the per-pixel rule
          for (int i = 0; i < n; ++i) {
            out[u + i] = detail::median_pixel(src, u + i, v, horizontal);
          }
          continue;
        }
        for (const auto& pr : detail::kSort7Pairs) {  // the network of sort7, inlined in this target
          const auto lo = hn::Min(x[pr[0]], x[pr[1]]);
          x[pr[1]] = hn::Max(x[pr[0]], x[pr[1]]);
          x[pr[0]] = lo;
        }
        hn::StoreU(x[3], df, out + u);
      }
    }
#endif
    for (; u < w; ++u) {
      out[u] = detail::median_pixel(src, u, v, horizontal);
    }
  }
}

}  // namespace ts::kernels::stereo::HWY_NAMESPACE
HWY_AFTER_NAMESPACE();

#if HWY_ONCE
namespace ts::kernels::stereo {
HWY_EXPORT(SobelRows);
HWY_EXPORT(DescriptorRows);
HWY_EXPORT(MatchRow);
HWY_EXPORT(SupportBestRun);

SupportBest support_best_run_ref(const std::uint8_t* const left[4], const std::uint8_t* const right_at_u[4], int d0,
                                 int count, bool ascending_d) noexcept {
  detail::BestTwo bt{{}, ascending_d};
  for (int k = 0; k < count; ++k) {
    bt.take(detail::support_cost_scalar(left, right_at_u, d0 + k), k);
  }
  return bt.r;
}
SupportBest support_best_run(const std::uint8_t* const left[4], const std::uint8_t* const right_at_u[4], int d0,
                             int count, bool ascending_d) noexcept {
  if (reference_forced()) {
    return support_best_run_ref(left, right_at_u, d0, count, ascending_d);
  }
  return HWY_DYNAMIC_DISPATCH(SupportBestRun)(left, right_at_u, d0, count, ascending_d);
}
HWY_EXPORT(SupportCounts);
HWY_EXPORT(ScanTriangles);

void scan_triangles_ref(std::span<const TriangleScan> tris, ImageView<std::int16_t> map) noexcept {
  for (const TriangleScan& s : tris) {
    detail::scan_columns_scalar(s, map);
  }
}

void scan_triangles(std::span<const TriangleScan> tris, ImageView<std::int16_t> map) noexcept {
  if (reference_forced()) {
    scan_triangles_ref(tris, map);
    return;
  }
  HWY_DYNAMIC_DISPATCH(ScanTriangles)(tris, map);
}

void support_counts_ref(ImageView<const std::int16_t> padded, int radius, int threshold,
                        ImageView<std::int16_t> count) {
  detail::check_counts(padded, radius, count);
  for (int y = 0; y < count.height(); ++y) {
    for (int x = 0; x < count.width(); ++x) {
      count.row(y)[x] = detail::support_count_pixel(padded, radius, threshold, x, y);
    }
  }
}

void support_counts(ImageView<const std::int16_t> padded, int radius, int threshold, ImageView<std::int16_t> count) {
  if (reference_forced()) {
    support_counts_ref(padded, radius, threshold, count);
    return;
  }
  detail::check_counts(padded, radius, count);
  HWY_DYNAMIC_DISPATCH(SupportCounts)(padded, radius, threshold, count);
}

HWY_EXPORT(LrCheckRow);
HWY_EXPORT(ComposeRow);

void lr_check_row_ref(float* left, const float* right, int width, float threshold, float invalid) noexcept {
  detail::lr_check_pixels(left, right, 0, width, threshold, invalid);
}
void lr_check_row(float* left, const float* right, int width, float threshold, float invalid) noexcept {
  if (reference_forced()) {
    lr_check_row_ref(left, right, width, threshold, invalid);
    return;
  }
  HWY_DYNAMIC_DISPATCH(LrCheckRow)(left, right, width, threshold, invalid);
}

int compose_row_ref(const float* src, const float* raw, const float* off, float* out, int width,
                    float no_value) noexcept {
  return detail::compose_pixels(src, raw, off, out, 0, width, no_value);
}
int compose_row(const float* src, const float* raw, const float* off, float* out, int width, float no_value) noexcept {
  if (reference_forced()) {
    return compose_row_ref(src, raw, off, out, width, no_value);
  }
  return HWY_DYNAMIC_DISPATCH(ComposeRow)(src, raw, off, out, width, no_value);
}

HWY_EXPORT(InterpolateColumns);

void interpolate_columns_ref(ImageView<float> map, int gap_width, bool extrapolate) {
  if (map.channels() != 1) {
    throw std::invalid_argument("interpolate_columns: the map must have one channel");
  }
  detail::interpolate_columns_scalar(map, gap_width, extrapolate, 0, map.width());
}
void interpolate_columns(ImageView<float> map, int gap_width, bool extrapolate) {
  if (reference_forced() || map.channels() != 1) {
    interpolate_columns_ref(map, gap_width, extrapolate);
    return;
  }
  HWY_DYNAMIC_DISPATCH(InterpolateColumns)(map, gap_width, extrapolate);
}

HWY_EXPORT(SegmentMasksRow);

void segment_masks_row_ref(const float* row, const float* up, int width, float threshold, std::uint64_t* valid,
                           std::uint64_t* join_left, std::uint64_t* join_up) noexcept {
  const int words = (width + 63) / 64;
  std::fill(valid, valid + words, 0);
  std::fill(join_left, join_left + words, 0);
  std::fill(join_up, join_up + words, 0);
  detail::segment_masks_pixels(row, up, threshold, valid, join_left, join_up, 0, width);
}
void segment_masks_row(const float* row, const float* up, int width, float threshold, std::uint64_t* valid,
                       std::uint64_t* join_left, std::uint64_t* join_up) noexcept {
  if (reference_forced()) {
    segment_masks_row_ref(row, up, width, threshold, valid, join_left, join_up);
    return;
  }
  HWY_DYNAMIC_DISPATCH(SegmentMasksRow)(row, up, width, threshold, valid, join_left, join_up);
}

HWY_EXPORT(InterpolateRows);

void interpolate_rows_ref(ImageView<float> map, int gap_width, bool extrapolate) {
  if (map.channels() != 1) {
    throw std::invalid_argument("interpolate_rows: the map must have one channel");
  }
  for (int v = 0; v < map.height(); ++v) {
    detail::interpolate_row_scalar(map.row(v), map.width(), gap_width, extrapolate);
  }
}
void interpolate_rows(ImageView<float> map, int gap_width, bool extrapolate) {
  if (reference_forced() || map.channels() != 1 || map.width() > 32768) {
    interpolate_rows_ref(map, gap_width, extrapolate);
    return;
  }
  HWY_DYNAMIC_DISPATCH(InterpolateRows)(map, gap_width, extrapolate);
}

HWY_EXPORT(AdaptiveMeanPass);
HWY_EXPORT(MedianPass);

void adaptive_mean_pass_ref(ImageView<const float> src, ImageView<float> dst, bool horizontal) {
  detail::check_filter(src, dst);
  for (int v = 0; v < src.height(); ++v) {
    for (int u = 0; u < src.width(); ++u) {
      dst.row(v)[u] = detail::adaptive_mean_pixel(src, u, v, horizontal);
    }
  }
}
void adaptive_mean_pass(ImageView<const float> src, ImageView<float> dst, bool horizontal) {
  if (reference_forced()) {
    adaptive_mean_pass_ref(src, dst, horizontal);
    return;
  }
  detail::check_filter(src, dst);
  HWY_DYNAMIC_DISPATCH(AdaptiveMeanPass)(src, dst, horizontal);
}
void median_pass_ref(ImageView<const float> src, ImageView<float> dst, bool horizontal) {
  detail::check_filter(src, dst);
  for (int v = 0; v < src.height(); ++v) {
    for (int u = 0; u < src.width(); ++u) {
      dst.row(v)[u] = detail::median_pixel(src, u, v, horizontal);
    }
  }
}
void median_pass(ImageView<const float> src, ImageView<float> dst, bool horizontal) {
  if (reference_forced()) {
    median_pass_ref(src, dst, horizontal);
    return;
  }
  detail::check_filter(src, dst);
  HWY_DYNAMIC_DISPATCH(MedianPass)(src, dst, horizontal);
}

void merge_cell_pairs(const std::int16_t* cells, int n_cells, int cell_stride, std::int16_t* pairs, int pair_stride) {
  if (n_cells < 0 || cell_stride < 1 || pair_stride < 1) {
    throw std::invalid_argument("merge_cell_pairs: bad sizes");
  }
  constexpr int kMaxD = 1 << kPairFlagShift;
  for (int c = 0; c < n_cells; ++c) {
    const std::int16_t* ca = cells + static_cast<std::ptrdiff_t>(c) * cell_stride;
    const std::int16_t* cb = ca + cell_stride;
    const int na = ca[0], nb = c + 1 < n_cells ? cb[0] : 0;
    if (na < 0 || na >= cell_stride || nb < 0 || nb >= cell_stride) {
      throw std::invalid_argument("merge_cell_pairs: a cell's count is outside its stride");
    }
    std::int16_t* out = pairs + static_cast<std::ptrdiff_t>(c) * pair_stride;
    int count = 0;
    for (int i = 1, k = 1; i <= na || k <= nb;) {
      const int da = i <= na ? ca[i] : kMaxD, db = k <= nb ? cb[k] : kMaxD;
      const int d = std::min(da, db);
      if (d < 0 || d >= kMaxD) {
        throw std::invalid_argument("merge_cell_pairs: disparity " + std::to_string(d) + " outside [0, 4096)");
      }
      const int flags = (da == d ? 1 : 0) | (db == d ? 2 : 0);
      i += flags & 1;
      k += flags >> 1;
      if (++count >= pair_stride) {
        throw std::invalid_argument("merge_cell_pairs: pair_stride " + std::to_string(pair_stride) +
                                    " is too small for the merged lists");
      }
      out[count] = static_cast<std::int16_t>(flags << kPairFlagShift | d);
    }
    out[0] = static_cast<std::int16_t>(count);
  }
}

void cell_lists_from_bits(const std::uint64_t* sets, int n_cells, int words, std::int16_t* cells, std::int16_t* pairs,
                          int stride) noexcept {
  const auto nw = static_cast<std::size_t>(words);
  for (int c = 0; c < n_cells; ++c) {
    const std::uint64_t* a = sets + static_cast<std::size_t>(c) * nw;
    const std::uint64_t* b = a + nw;  // the next cell's set, read only when there is one
    const bool has_next = c + 1 < n_cells;
    std::int16_t* cell = cells + static_cast<std::ptrdiff_t>(c) * stride;
    std::int16_t* pair = pairs + static_cast<std::ptrdiff_t>(c) * stride;
    int count = 0, pair_count = 0;
    for (std::size_t k = 0; k < nw; ++k) {
      const std::uint64_t bk = has_next ? b[k] : 0;
      for (std::uint64_t m = a[k] | bk; m != 0; m &= m - 1) {
        const int bit = std::countr_zero(m);
        const int d = 64 * static_cast<int>(k) + bit;
        const int in_a = static_cast<int>((a[k] >> bit) & 1), in_b = static_cast<int>((bk >> bit) & 1);
        if (in_a != 0) {
          cell[1 + count++] = static_cast<std::int16_t>(d);
        }
        pair[1 + pair_count++] = static_cast<std::int16_t>((in_a | in_b << 1) << kPairFlagShift | d);
      }
    }
    cell[0] = static_cast<std::int16_t>(count);
    pair[0] = static_cast<std::int16_t>(pair_count);
  }
}

void match_row_ref(const MatchRowArgs& a) noexcept {
  for (int u = a.u_begin; u < a.u_end; ++u) {
    detail::match_pixel(a, u);
  }
}
void match_row(const MatchRowArgs& a) noexcept {
  if (reference_forced() || (!a.dense && a.pairs == nullptr)) {
    match_row_ref(a);
    return;
  }
  HWY_DYNAMIC_DISPATCH(MatchRow)(a);
}

namespace {

void sobel_borders(ImageView<std::uint8_t> du, ImageView<std::uint8_t> dv) {
  const int w = du.width(), h = du.height();
  for (int v = 0; v < h; ++v) {
    if (v == 0 || v == h - 1) {
      std::memset(du.row(v), 128, static_cast<std::size_t>(w));
      std::memset(dv.row(v), 128, static_cast<std::size_t>(w));
    } else {
      du.row(v)[0] = dv.row(v)[0] = 128;
      du.row(v)[w - 1] = dv.row(v)[w - 1] = 128;
    }
  }
}

void check_sobel(const ImageView<const std::uint8_t>& img, const ImageView<std::uint8_t>& du,
                 const ImageView<std::uint8_t>& dv) {
  detail::check_same("sobel", img.width(), img.height(), img.channels(), du.width(), du.height(), du.channels());
  detail::check_same("sobel", img.width(), img.height(), img.channels(), dv.width(), dv.height(), dv.channels());
  if (img.channels() != 1 || img.width() < 3 || img.height() < 3) {
    throw std::invalid_argument("sobel: needs a 1-channel image of at least 3x3");
  }
}

void descriptor_borders(ImageView<std::uint8_t> desc) {
  const int w = desc.width(), h = desc.height();
  for (int v = 0; v < h; ++v) {
    std::uint8_t* row = desc.row(v);
    if (v < 3 || v >= h - 3) {
      std::memset(row, 128, static_cast<std::size_t>(w) * kDescBytes);
    } else {
      std::memset(row, 128, 3 * kDescBytes);
      std::memset(row + static_cast<std::ptrdiff_t>(w - 3) * kDescBytes, 128, 3 * kDescBytes);
    }
  }
}

void check_descriptor(const ImageView<const std::uint8_t>& du, const ImageView<const std::uint8_t>& dv,
                      const ImageView<std::uint8_t>& desc) {
  detail::check_same("descriptor", du.width(), du.height(), du.channels(), dv.width(), dv.height(), dv.channels());
  detail::check_same("descriptor", du.width(), du.height(), kDescBytes, desc.width(), desc.height(), desc.channels());
  if (du.width() < 7 || du.height() < 7) {
    throw std::invalid_argument("descriptor: needs at least 7x7 pixels");
  }
}

}  // namespace

void sobel_ref(ImageView<const std::uint8_t> img, ImageView<std::uint8_t> du, ImageView<std::uint8_t> dv) {
  check_sobel(img, du, dv);
  for (int v = 1; v < img.height() - 1; ++v) {
    detail::sobel_row_scalar(img.row(v - 1), img.row(v), img.row(v + 1), du.row(v), dv.row(v), 1, img.width());
  }
  sobel_borders(du, dv);
}

void sobel(ImageView<const std::uint8_t> img, ImageView<std::uint8_t> du, ImageView<std::uint8_t> dv) {
  if (reference_forced()) {
    sobel_ref(img, du, dv);
    return;
  }
  check_sobel(img, du, dv);
  HWY_DYNAMIC_DISPATCH(SobelRows)
  (img.data(), img.stride_bytes(), du.data(), du.stride_bytes(), dv.data(), dv.stride_bytes(), img.width(),
   img.height());
  sobel_borders(du, dv);
}

void descriptor_ref(ImageView<const std::uint8_t> du, ImageView<const std::uint8_t> dv, ImageView<std::uint8_t> desc) {
  check_descriptor(du, dv, desc);
  for (int v = 3; v < du.height() - 3; ++v) {
    for (int u = 3; u < du.width() - 3; ++u) {
      for (int k = 0; k < kDescBytes; ++k) {
        const auto& s = detail::kSlots[k];
        desc.row(v)[u * kDescBytes + k] = (s.from_dv ? dv : du).at(u + s.dx, v + s.dy);
      }
    }
  }
  descriptor_borders(desc);
}

void descriptor(ImageView<const std::uint8_t> du, ImageView<const std::uint8_t> dv, ImageView<std::uint8_t> desc) {
  if (reference_forced()) {
    descriptor_ref(du, dv, desc);
    return;
  }
  check_descriptor(du, dv, desc);
  HWY_DYNAMIC_DISPATCH(DescriptorRows)
  (du.data(), du.stride_bytes(), dv.data(), dv.stride_bytes(), desc.data(), desc.stride_bytes(), du.width(),
   du.height());
  descriptor_borders(desc);
}

int descriptor_texture(const std::uint8_t* desc) noexcept {
  int t = 0;
  for (int i = 0; i < kDescBytes; ++i) {
    t += std::abs(static_cast<int>(desc[i]) - 128);
  }
  return t;
}

}  // namespace ts::kernels::stereo
#endif  // HWY_ONCE
