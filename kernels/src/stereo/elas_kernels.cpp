// ELAS integer kernels: scalar references and Highway SIMD paths (see elas_kernels.hpp).
#include <algorithm>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <stdexcept>
#include <string>

#include "ts/kernels/dispatch.hpp"
#include "ts/kernels/stereo/elas_kernels.hpp"

#undef HWY_TARGET_INCLUDE
#define HWY_TARGET_INCLUDE "stereo/elas_kernels.cpp"
#include <hwy/foreach_target.h>  // IWYU pragma: keep
#include <hwy/highway.h>

#ifndef TS_KERNELS_ELAS_SHARED_
#define TS_KERNELS_ELAS_SHARED_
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

// The dense-matching rules of match_span, generic in the SAD of two descriptors, so the reference
// and every SIMD target share them exactly (only the integer SAD differs in how it is computed).
// The dense-matching rules of match_span, generic in how a batch of descriptor SADs is computed
// (scalar for the reference, SIMD per target); everything else is shared, so all paths agree.
// SadBatch(l, r_at_u, step, ds, n, out): out[k] = SAD(l, r_at_u + step * ds[k]).
inline constexpr int kMaxCandidates = 1024 + 64;

template <class SadBatch>
inline void match_span_generic(const MatchSpanArgs& a, SadBatch&& sad_batch) {
  const int u = a.u;
  const int d_limit = std::min(a.disp_max, a.other_sign > 0 ? u : a.width - 1 - u);
  if (d_limit < a.disp_min) {
    return;
  }
  const std::ptrdiff_t step = -static_cast<std::ptrdiff_t>(a.other_sign) * kDescBytes;  // per unit of d
  const int cell_x = u / a.grid_size;
  std::int16_t ds[kMaxCandidates];
  std::uint16_t cost[kMaxCandidates];
  for (int v = a.v_begin; v < a.v_end; ++v) {
    const std::ptrdiff_t row = static_cast<std::ptrdiff_t>(std::clamp(v, 2, a.height - 3)) * a.desc_stride;
    const std::uint8_t* l = a.own + row + static_cast<std::ptrdiff_t>(u) * kDescBytes;
    if (a.match_texture > 0 && texture16(l) < a.match_texture) {
      continue;
    }
    const std::uint8_t* r_at_u = a.other + row + static_cast<std::ptrdiff_t>(u) * kDescBytes;
    const int d_plane =
        static_cast<int>(a.plane_a * static_cast<float>(u) + a.plane_b * static_cast<float>(v) + a.plane_c);
    const int band_lo = std::max(d_plane - a.band_radius, a.disp_min);
    const int band_hi = std::min(d_plane + a.band_radius, d_limit);
    int n = 0;
    int n_grid = 0;
    if (a.dense) {
      for (int d = a.disp_min; d <= d_limit; ++d) {
        ds[n++] = static_cast<std::int16_t>(d);
      }
    } else {
      const std::int16_t* cell =
          a.grid + (static_cast<std::ptrdiff_t>(v / a.grid_size) * a.grid_w + cell_x) * a.grid_stride;
      for (int k = 1; k <= cell[0] && cell[k] <= d_limit; ++k) {
        ds[n++] = cell[k];
      }
      n_grid = n;
      for (int d = band_lo; d <= band_hi; ++d) {
        ds[n++] = static_cast<std::int16_t>(d);
      }
    }
    if (n == 0) {
      continue;
    }
    sad_batch(l, r_at_u, step, ds, n, cost);
    // Prior on band candidates (dense: on every candidate inside the band), then the first strict
    // minimum below 10000, branch-free.
    int best = 10000;
    int best_d = -1;
    for (int k = 0; k < n; ++k) {
      const int d = ds[k];
      const bool in_band = a.dense ? (d >= band_lo && d <= band_hi) : k >= n_grid;
      const int c = cost[k] + (in_band && a.plane_valid ? a.prior[std::abs(d - d_plane)] : 0);
      const bool better = c < best;
      best = better ? c : best;
      best_d = better ? d : best_d;
    }
    if (best_d < 0) {
      continue;
    }
    a.out[v * a.out_stride + u] = static_cast<float>(best_d);
    if (a.subpixel != nullptr) {
      float off = 0.0f;
      if (best_d - 1 >= a.disp_min && best_d + 1 <= d_limit) {
        const std::int16_t three[3] = {static_cast<std::int16_t>(best_d - 1), static_cast<std::int16_t>(best_d),
                                       static_cast<std::int16_t>(best_d + 1)};
        std::uint16_t c3[3];
        sad_batch(l, r_at_u, step, three, 3, c3);
        const int denom = c3[0] - 2 * c3[1] + c3[2];
        if (denom > 0) {
          off = std::clamp(0.5f * static_cast<float>(c3[0] - c3[2]) / static_cast<float>(denom), -0.5f, 0.5f);
        }
      }
      a.subpixel[v * a.out_stride + u] = off;
    }
  }
}

inline void sad_batch_scalar(const std::uint8_t* l, const std::uint8_t* r_at_u, std::ptrdiff_t step,
                             const std::int16_t* ds, int n, std::uint16_t* out) {
  for (int k = 0; k < n; ++k) {
    out[k] = sad16_scalar(l, r_at_u + step * ds[k]);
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

static void SadRun(const std::uint8_t* left, const std::uint8_t* right_at_u, int d0, int count, std::uint16_t* out) {
  int k = 0;
#if HWY_TARGET != HWY_SCALAR
  const hn::ScalableTag<std::uint8_t> d8;
  const hn::Repartition<std::uint64_t, decltype(d8)> d64;
  constexpr int kMaxPer = 4;  // descriptors per vector (64-byte vectors hold 4)
  const int per = static_cast<int>(hn::Lanes(d8)) / kDescBytes;
  const auto l = hn::LoadDup128(d8, left);
  HWY_ALIGN std::uint64_t sums[2 * kMaxPer];
  for (; k + per <= count; k += per) {
    // Descriptors of d = d0+k .. d0+k+per-1 are contiguous, highest d first in memory.
    const std::uint8_t* r = right_at_u - kDescBytes * (d0 + k + per - 1);
    const auto s = hn::SumsOf8(AbsDiffU8(l, hn::LoadU(d8, r)));
    hn::Store(s, d64, sums);
    for (int i = 0; i < per; ++i) {
      out[k + per - 1 - i] = static_cast<std::uint16_t>(sums[2 * i] + sums[2 * i + 1]);
    }
  }
#endif
  for (; k < count; ++k) {
    out[k] = detail::sad16_scalar(left, right_at_u - kDescBytes * (d0 + k));
  }
}

static void SadList(const std::uint8_t* left, const std::uint8_t* right_at_u, const std::int16_t* ds, int n,
                    std::uint16_t* out) {
#if HWY_TARGET != HWY_SCALAR
  const hn::Full128<std::uint8_t> d8;
  const hn::Full128<std::uint64_t> d64;
  const auto l = hn::LoadU(d8, left);
  for (int k = 0; k < n; ++k) {
    const auto s = hn::SumsOf8(AbsDiffU8(l, hn::LoadU(d8, right_at_u - kDescBytes * ds[k])));
    out[k] = static_cast<std::uint16_t>(hn::GetLane(hn::SumOfLanes(d64, s)));
  }
#else
  for (int k = 0; k < n; ++k) {
    out[k] = detail::sad16_scalar(left, right_at_u - kDescBytes * ds[k]);
  }
#endif
}

static void SupportCostRun(const std::uint8_t* const* left, const std::uint8_t* const* right_at_u, int d0, int count,
                           std::uint32_t* out) {
  int k = 0;
#if HWY_TARGET != HWY_SCALAR
  const hn::ScalableTag<std::uint8_t> d8;
  const hn::Repartition<std::uint64_t, decltype(d8)> d64;
  constexpr int kMaxPer = 4;
  const int per = static_cast<int>(hn::Lanes(d8)) / kDescBytes;
  const auto l0 = hn::LoadDup128(d8, left[0]), l1 = hn::LoadDup128(d8, left[1]);
  const auto l2 = hn::LoadDup128(d8, left[2]), l3 = hn::LoadDup128(d8, left[3]);
  HWY_ALIGN std::uint64_t sums[2 * kMaxPer];
  for (; k + per <= count; k += per) {
    const std::ptrdiff_t off = -static_cast<std::ptrdiff_t>(kDescBytes) * (d0 + k + per - 1);
    auto s = hn::SumsOf8(AbsDiffU8(l0, hn::LoadU(d8, right_at_u[0] + off)));
    s = hn::Add(s, hn::SumsOf8(AbsDiffU8(l1, hn::LoadU(d8, right_at_u[1] + off))));
    s = hn::Add(s, hn::SumsOf8(AbsDiffU8(l2, hn::LoadU(d8, right_at_u[2] + off))));
    s = hn::Add(s, hn::SumsOf8(AbsDiffU8(l3, hn::LoadU(d8, right_at_u[3] + off))));
    hn::Store(s, d64, sums);
    for (int i = 0; i < per; ++i) {
      out[k + per - 1 - i] = static_cast<std::uint32_t>(sums[2 * i] + sums[2 * i + 1]);
    }
  }
#endif
  for (; k < count; ++k) {
    std::uint32_t c = 0;
    for (int i = 0; i < 4; ++i) {
      c += detail::sad16_scalar(left[i], right_at_u[i] - kDescBytes * (d0 + k));
    }
    out[k] = c;
  }
}

static void MatchSpan(const MatchSpanArgs& a) {
#if HWY_TARGET != HWY_SCALAR
  detail::match_span_generic(a, [](const std::uint8_t* l, const std::uint8_t* r_at_u, std::ptrdiff_t step,
                                   const std::int16_t* ds, int n, std::uint16_t* out) {
    const hn::Full128<std::uint8_t> d8;
    const auto lv = hn::LoadU(d8, l);
    for (int k = 0; k < n; ++k) {
      const auto s = hn::SumsOf8(AbsDiffU8(lv, hn::LoadU(d8, r_at_u + step * ds[k])));
      out[k] = static_cast<std::uint16_t>(hn::GetLane(hn::Add(s, hn::Shuffle01(s))));
    }
  });
#else
  detail::match_span_generic(a, detail::sad_batch_scalar);
#endif
}

}  // namespace ts::kernels::stereo::HWY_NAMESPACE
HWY_AFTER_NAMESPACE();

#if HWY_ONCE
namespace ts::kernels::stereo {
HWY_EXPORT(SobelRows);
HWY_EXPORT(DescriptorRows);
HWY_EXPORT(SadRun);
HWY_EXPORT(SadList);
HWY_EXPORT(SupportCostRun);
HWY_EXPORT(MatchSpan);

void match_span_ref(const MatchSpanArgs& a) noexcept { detail::match_span_generic(a, detail::sad_batch_scalar); }
void match_span(const MatchSpanArgs& a) noexcept {
  if (reference_forced()) {
    match_span_ref(a);
    return;
  }
  HWY_DYNAMIC_DISPATCH(MatchSpan)(a);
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

void sad_run_ref(const std::uint8_t* left, const std::uint8_t* right_at_u, int d0, int count,
                 std::uint16_t* out) noexcept {
  for (int k = 0; k < count; ++k) {
    out[k] = detail::sad16_scalar(left, right_at_u - kDescBytes * (d0 + k));
  }
}
void sad_run(const std::uint8_t* left, const std::uint8_t* right_at_u, int d0, int count, std::uint16_t* out) noexcept {
  if (reference_forced()) {
    sad_run_ref(left, right_at_u, d0, count, out);
    return;
  }
  HWY_DYNAMIC_DISPATCH(SadRun)(left, right_at_u, d0, count, out);
}

void sad_list_ref(const std::uint8_t* left, const std::uint8_t* right_at_u, std::span<const std::int16_t> ds,
                  std::uint16_t* out) noexcept {
  for (std::size_t k = 0; k < ds.size(); ++k) {
    out[k] = detail::sad16_scalar(left, right_at_u - kDescBytes * ds[k]);
  }
}
void sad_list(const std::uint8_t* left, const std::uint8_t* right_at_u, std::span<const std::int16_t> ds,
              std::uint16_t* out) noexcept {
  if (reference_forced()) {
    sad_list_ref(left, right_at_u, ds, out);
    return;
  }
  HWY_DYNAMIC_DISPATCH(SadList)(left, right_at_u, ds.data(), static_cast<int>(ds.size()), out);
}

void support_cost_run_ref(const std::uint8_t* const left[4], const std::uint8_t* const right_at_u[4], int d0, int count,
                          std::uint32_t* out) noexcept {
  for (int k = 0; k < count; ++k) {
    std::uint32_t c = 0;
    for (int i = 0; i < 4; ++i) {
      c += detail::sad16_scalar(left[i], right_at_u[i] - kDescBytes * (d0 + k));
    }
    out[k] = c;
  }
}
void support_cost_run(const std::uint8_t* const left[4], const std::uint8_t* const right_at_u[4], int d0, int count,
                      std::uint32_t* out) noexcept {
  if (reference_forced()) {
    support_cost_run_ref(left, right_at_u, d0, count, out);
    return;
  }
  HWY_DYNAMIC_DISPATCH(SupportCostRun)(left, right_at_u, d0, count, out);
}

}  // namespace ts::kernels::stereo
#endif  // HWY_ONCE
