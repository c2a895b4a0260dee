// Pyramids, Scharr gradients, pyramidal Lucas-Kanade and patch NCC: scalar references and
// Highway SIMD paths (see ts/kernels/tracking/optical_flow.hpp).
//
// SIMD layout: pyramid and gradients run along rows (integer, bit-exact). Lucas-Kanade and NCC run
// one point per lane: every window sample of every lane is fetched with 32-bit gathers (four 8-bit
// pixels or two 16-bit gradients per gather), interpolated separably (first along x with the
// lane's fx, then along y with its fy; the reference does the same in the same order), and the
// sums are accumulated per lane in window order, so a lane computes what the reference computes.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <stdexcept>
#include <string>

#include "ts/kernels/dispatch.hpp"
#include "ts/kernels/tracking/optical_flow.hpp"

#undef HWY_TARGET_INCLUDE
#define HWY_TARGET_INCLUDE "tracking/optical_flow.cpp"
#include <hwy/foreach_target.h>  // IWYU pragma: keep
#include <hwy/highway.h>

#ifndef TS_KERNELS_OPTICAL_FLOW_SHARED_
#define TS_KERNELS_OPTICAL_FLOW_SHARED_
namespace ts::kernels::flow_detail {

/// Lanes the workspace is sized for (the widest float vector any Highway target may have).
inline constexpr int kMaxLanes = 64;
inline constexpr int kMaxSamples = kMaxFlowWindow * kMaxFlowWindow;
/// Workspace floats: templates I, Ix, Iy and one sampled window (4 x samples), the window of a
/// second image for NCC shares them; plus two interpolated rows and one pixel row.
inline constexpr int kWorkspaceFloats = (4 * kMaxSamples + 3 * (kMaxFlowWindow + 1)) * kMaxLanes;
/// Scharr gradients are 32 x the derivative in grey levels per pixel.
inline constexpr float kGradScale = 1.0f / 32.0f;

/// One pyramid level as raw pointers (element strides), pixel (0, 0) at `img`.
struct LevelPtrs {
  const std::uint8_t* img;
  const std::int16_t* gx;
  const std::int16_t* gy;
  std::ptrdiff_t stride;   // u8 elements
  std::ptrdiff_t gstride;  // int16 elements
  int width, height, border;
};

struct LkArgs {
  LevelPtrs prev[9];
  LevelPtrs next[9];
  int top_level;
  const Point2f* from;
  Point2f* to;
  std::uint8_t* ok;
  std::size_t count;
  int window, max_iterations;
  float epsilon_px, min_eigen;
  float* ws;
};

struct NccArgs {
  LevelPtrs a, b;
  const Point2f* pa;
  const Point2f* pb;
  float* ncc;
  std::size_t count;
  int patch;
  float* ws;
};

/// Window top-left (x0, y0) fits: every sample and the extra column/row of bilinear neighbours
/// (plus the 3 bytes a 32-bit gather reads past them) stay inside the level's border.
[[nodiscard]] inline float window_lo(const LevelPtrs& l) { return static_cast<float>(-l.border + 1); }
[[nodiscard]] inline float window_hi_x(const LevelPtrs& l, int win) {
  return static_cast<float>(l.width + l.border - 2 - win);
}
[[nodiscard]] inline float window_hi_y(const LevelPtrs& l, int win) {
  return static_cast<float>(l.height + l.border - 2 - win);
}

}  // namespace ts::kernels::flow_detail
#endif

HWY_BEFORE_NAMESPACE();
namespace ts::kernels::HWY_NAMESPACE {
namespace hn = hwy::HWY_NAMESPACE;

// ---------------------------------------------------------------------------------------------
// Pyramid rows (integer).

// Vertical 1-4-6-4-1 sum of rows s-2..s+2 (pointers at column -2), columns [-2, count - 2).
static void PyrVertical(const std::uint8_t* s, std::ptrdiff_t stride, std::uint16_t* tmp, int count) {
  const hn::ScalableTag<std::uint16_t> d16;
  const hn::Rebind<std::uint8_t, decltype(d16)> d8;
  const int n = static_cast<int>(hn::Lanes(d16));
  const std::uint8_t* r0 = s - 2 * stride;
  const std::uint8_t* r1 = s - stride;
  const std::uint8_t* r3 = s + stride;
  const std::uint8_t* r4 = s + 2 * stride;
  int c = 0;
  for (; c + n <= count; c += n) {
    const auto a = hn::Add(hn::PromoteTo(d16, hn::LoadU(d8, r0 + c)), hn::PromoteTo(d16, hn::LoadU(d8, r4 + c)));
    const auto b = hn::Add(hn::PromoteTo(d16, hn::LoadU(d8, r1 + c)), hn::PromoteTo(d16, hn::LoadU(d8, r3 + c)));
    const auto m = hn::PromoteTo(d16, hn::LoadU(d8, s + c));
    const auto sum = hn::Add(hn::Add(a, hn::ShiftLeft<2>(b)), hn::Add(hn::ShiftLeft<2>(m), hn::ShiftLeft<1>(m)));
    hn::StoreU(sum, d16, tmp + c);
  }
  for (; c < count; ++c) {
    tmp[c] = static_cast<std::uint16_t>(r0[c] + r4[c] + 4 * (r1[c] + r3[c]) + 6 * s[c]);
  }
}

// Horizontal 1-4-6-4-1 with decimation: out[x] from t[2x-2..2x+2] (t valid from index -2).
static void PyrHorizontal(const std::uint16_t* t, std::uint8_t* out, int width) {
  const hn::ScalableTag<std::uint16_t> d16;
  const hn::RebindToSigned<decltype(d16)> di16;
  const hn::Rebind<std::uint8_t, decltype(di16)> d8;
  const int n = static_cast<int>(hn::Lanes(d16));
  const auto round = hn::Set(d16, 128);
  int x = 0;
  for (; x + n <= width; x += n) {
    hn::Vec<decltype(d16)> e0, o0, e1, o1, e2, o2;
    hn::LoadInterleaved2(d16, t + 2 * x - 2, e0, o0);
    hn::LoadInterleaved2(d16, t + 2 * x, e1, o1);
    hn::LoadInterleaved2(d16, t + 2 * x + 2, e2, o2);
    auto sum = hn::Add(hn::Add(e0, e2), hn::ShiftLeft<2>(hn::Add(o0, o1)));
    sum = hn::Add(sum, hn::Add(hn::ShiftLeft<2>(e1), hn::ShiftLeft<1>(e1)));
    sum = hn::ShiftRight<8>(hn::Add(sum, round));  // <= 255: the signed demotion is exact
    hn::StoreU(hn::DemoteTo(d8, hn::BitCast(di16, sum)), d8, out + x);
  }
  for (; x < width; ++x) {
    const int i = 2 * x;
    out[x] = static_cast<std::uint8_t>((t[i - 2] + t[i + 2] + 4 * (t[i - 1] + t[i + 1]) + 6 * t[i] + 128) >> 8);
  }
}

// Scharr x and y gradients of row s (pointers at the first output column), `count` columns.
static void ScharrRow(const std::uint8_t* s, std::ptrdiff_t stride, std::int16_t* gx, std::int16_t* gy, int count) {
  const hn::ScalableTag<std::int16_t> d16;
  const hn::Rebind<std::uint8_t, decltype(d16)> d8;
  const int n = static_cast<int>(hn::Lanes(d16));
  const auto three = hn::Set(d16, 3);
  const auto ten = hn::Set(d16, 10);
  const std::uint8_t* up = s - stride;
  const std::uint8_t* dn = s + stride;
  auto ld = [&](const std::uint8_t* p) { return hn::PromoteTo(d16, hn::LoadU(d8, p)); };
  int c = 0;
  for (; c + n <= count; c += n) {
    const auto dx_up = hn::Sub(ld(up + c + 1), ld(up + c - 1));
    const auto dx_md = hn::Sub(ld(s + c + 1), ld(s + c - 1));
    const auto dx_dn = hn::Sub(ld(dn + c + 1), ld(dn + c - 1));
    hn::StoreU(hn::Add(hn::Mul(hn::Add(dx_up, dx_dn), three), hn::Mul(dx_md, ten)), d16, gx + c);
    const auto dy_l = hn::Sub(ld(dn + c - 1), ld(up + c - 1));
    const auto dy_m = hn::Sub(ld(dn + c), ld(up + c));
    const auto dy_r = hn::Sub(ld(dn + c + 1), ld(up + c + 1));
    hn::StoreU(hn::Add(hn::Mul(hn::Add(dy_l, dy_r), three), hn::Mul(dy_m, ten)), d16, gy + c);
  }
  for (; c < count; ++c) {
    gx[c] = static_cast<std::int16_t>(3 * (up[c + 1] - up[c - 1] + dn[c + 1] - dn[c - 1]) + 10 * (s[c + 1] - s[c - 1]));
    gy[c] = static_cast<std::int16_t>(3 * (dn[c - 1] - up[c - 1] + dn[c + 1] - up[c + 1]) + 10 * (dn[c] - up[c]));
  }
}

// ---------------------------------------------------------------------------------------------
// Window sampling, one point per lane.

using DF = hn::ScalableTag<float>;
using DI = hn::RebindToSigned<DF>;
using VF = hn::Vec<DF>;
using VI = hn::Vec<DI>;

// Samples a win x win window of an 8-bit image (kGrad false) or of a 16-bit gradient plane (kGrad
// true, scaled to grey levels per pixel): lane i's top-left sample is at element offset off[i] from
// `img` plus (fx[i], fy[i]). out[k * N + i], k = row * win + col.
template <bool kGrad>
static void SampleWindow(const void* img, std::ptrdiff_t stride, VI off, VF fx, VF fy, int win, float* out,
                         float* scratch) {
  const DF df;
  const DI di;
  const std::size_t N = hn::Lanes(df);
  float* prow = scratch;                              // win + 1 pixels of one image row
  float* hprev = scratch + (kMaxFlowWindow + 1) * N;  // win values interpolated along x
  float* hcur = hprev + (kMaxFlowWindow + 1) * N;
  const auto* base = static_cast<const std::int32_t*>(img);
  const VI mask = hn::Set(di, 0xFF);
  const VF scale = hn::Set(df, flow_detail::kGradScale);
  const VI boff = kGrad ? hn::Add(off, off) : off;  // byte offsets
  const int px_per_word = kGrad ? 2 : 4;
  const int words = (win + px_per_word) / px_per_word;
  const auto row_bytes = static_cast<std::int32_t>(kGrad ? 2 * stride : stride);
  auto put = [&](int k, VI v) {
    if (k > win) return;
    if constexpr (kGrad) {
      hn::Store(hn::Mul(hn::ConvertTo(df, v), scale), df, prow + static_cast<std::size_t>(k) * N);
    } else {
      hn::Store(hn::ConvertTo(df, v), df, prow + static_cast<std::size_t>(k) * N);
    }
  };
  for (int r = 0; r <= win; ++r) {
    const VI roff = hn::Add(boff, hn::Set(di, r * row_bytes));
    for (int w = 0; w < words; ++w) {
      const VI v = hn::GatherOffset(di, base, hn::Add(roff, hn::Set(di, 4 * w)));
      const int k = px_per_word * w;
      if constexpr (kGrad) {  // two little-endian int16, sign-extended
        put(k, hn::ShiftRight<16>(hn::ShiftLeft<16>(v)));
        put(k + 1, hn::ShiftRight<16>(v));
      } else {  // four bytes
        put(k, hn::And(v, mask));
        put(k + 1, hn::And(hn::ShiftRight<8>(v), mask));
        put(k + 2, hn::And(hn::ShiftRight<16>(v), mask));
        put(k + 3, hn::And(hn::ShiftRight<24>(v), mask));
      }
    }
    for (int j = 0; j < win; ++j) {
      const VF p0 = hn::Load(df, prow + j * N);
      const VF p1 = hn::Load(df, prow + (j + 1) * N);
      const VF h = hn::MulAdd(fx, hn::Sub(p1, p0), p0);
      if (r > 0) {
        const VF hp = hn::Load(df, hprev + j * N);
        hn::Store(hn::MulAdd(fy, hn::Sub(h, hp), hp), df, out + static_cast<std::size_t>((r - 1) * win + j) * N);
      }
      hn::Store(h, df, hcur + j * N);
    }
    std::swap(hprev, hcur);
  }
}

// For window centres (cx, cy) on level l: lanes whose window fits, the element offset of the
// window's top-left pixel (0 for lanes that do not fit) and the fractional parts.
struct WindowPlace {
  hn::Mask<DF> fits;
  VI off;
  VF fx, fy;
};
static WindowPlace PlaceWindow(const flow_detail::LevelPtrs& l, std::ptrdiff_t stride, VF cx, VF cy, int win) {
  const DF df;
  const DI di;
  const int half = win / 2;  // win is odd
  const VF r = hn::Set(df, static_cast<float>(half));
  const VF fl_x = hn::Floor(cx);
  const VF fl_y = hn::Floor(cy);
  const VF x0 = hn::Sub(fl_x, r);
  const VF y0 = hn::Sub(fl_y, r);
  const VF lo = hn::Set(df, flow_detail::window_lo(l));
  auto fits = hn::And(hn::Ge(x0, lo), hn::Ge(y0, lo));
  fits = hn::And(fits, hn::And(hn::Le(x0, hn::Set(df, flow_detail::window_hi_x(l, win))),
                               hn::Le(y0, hn::Set(df, flow_detail::window_hi_y(l, win)))));
  const VF zero = hn::Zero(df);
  const VI ix = hn::ConvertTo(di, hn::IfThenElseZero(fits, x0));
  const VI iy = hn::ConvertTo(di, hn::IfThenElseZero(fits, y0));
  const VI off = hn::Add(hn::Mul(iy, hn::Set(di, static_cast<std::int32_t>(stride))), ix);
  return {fits, off, hn::IfThenElse(fits, hn::Sub(cx, fl_x), zero), hn::IfThenElse(fits, hn::Sub(cy, fl_y), zero)};
}

// ---------------------------------------------------------------------------------------------
// Lucas-Kanade, one batch of up to N points per pass.

static void LkTrack(const flow_detail::LkArgs& a) {
  const DF df;
  const DI di;
  const std::size_t N = hn::Lanes(df);
  const int win = a.window;
  const int ns = win * win;
  float* t_i = a.ws;
  float* t_x = t_i + static_cast<std::size_t>(ns) * N;
  float* t_y = t_x + static_cast<std::size_t>(ns) * N;
  float* j_w = t_y + static_cast<std::size_t>(ns) * N;
  float* scratch = j_w + static_cast<std::size_t>(ns) * N;
  const VF eps2 = hn::Set(df, a.epsilon_px * a.epsilon_px);
  const VF min_eig = hn::Set(df, a.min_eigen * static_cast<float>(ns));
  const VF big = hn::Set(df, 1e30f);
  alignas(64) float bx[flow_detail::kMaxLanes];
  alignas(64) float by[flow_detail::kMaxLanes];
  alignas(64) float ox[flow_detail::kMaxLanes];
  alignas(64) float oy[flow_detail::kMaxLanes];
  alignas(64) std::int32_t st[flow_detail::kMaxLanes];
  for (std::size_t b0 = 0; b0 < a.count; b0 += N) {
    const std::size_t m = std::min(N, a.count - b0);
    for (std::size_t i = 0; i < N; ++i) {
      const Point2f p = a.from[b0 + (i < m ? i : 0)];
      bx[i] = p.x;
      by[i] = p.y;
    }
    const VF px = hn::Load(df, bx);
    const VF py = hn::Load(df, by);
    // Lanes past the batch end and non-finite points start lost.
    const auto lane_ok = hn::RebindMask(df, hn::Lt(hn::Iota(di, 0), hn::Set(di, static_cast<std::int32_t>(m))));
    auto status = hn::And(lane_ok, hn::And(hn::Lt(hn::Abs(px), big), hn::Lt(hn::Abs(py), big)));
    VF gx = hn::Zero(df), gy = hn::Zero(df);
    for (int l = a.top_level; l >= 0; --l) {
      const auto& P = a.prev[l];
      const auto& Q = a.next[l];
      const VF s = hn::Set(df, 1.0f / static_cast<float>(1 << l));
      const VF plx = hn::Mul(px, s);
      const VF ply = hn::Mul(py, s);
      const WindowPlace tp = PlaceWindow(P, P.stride, plx, ply, win);
      const WindowPlace tg = PlaceWindow(P, P.gstride, plx, ply, win);
      SampleWindow<false>(P.img, P.stride, tp.off, tp.fx, tp.fy, win, t_i, scratch);
      SampleWindow<true>(P.gx, P.gstride, tg.off, tg.fx, tg.fy, win, t_x, scratch);
      SampleWindow<true>(P.gy, P.gstride, tg.off, tg.fx, tg.fy, win, t_y, scratch);
      VF sxx = hn::Zero(df), sxy = hn::Zero(df), syy = hn::Zero(df);
      for (int k = 0; k < ns; ++k) {
        const VF ix = hn::Load(df, t_x + k * N);
        const VF iy = hn::Load(df, t_y + k * N);
        sxx = hn::MulAdd(ix, ix, sxx);
        sxy = hn::MulAdd(ix, iy, sxy);
        syy = hn::MulAdd(iy, iy, syy);
      }
      const VF det = hn::Sub(hn::Mul(sxx, syy), hn::Mul(sxy, sxy));
      const VF dd = hn::Sub(sxx, syy);
      const VF disc = hn::Sqrt(hn::MulAdd(dd, dd, hn::Mul(hn::Set(df, 4.0f), hn::Mul(sxy, sxy))));
      const VF eig2 = hn::Sub(hn::Add(sxx, syy), disc);  // 2 x the smaller eigenvalue
      const auto usable =
          hn::And(tp.fits, hn::And(hn::Ge(eig2, hn::Add(min_eig, min_eig)), hn::Gt(det, hn::Set(df, 1e-6f))));
      if (l == 0) status = hn::And(status, usable);
      const VF inv = hn::Div(hn::Set(df, 1.0f), hn::IfThenElse(usable, det, hn::Set(df, 1.0f)));
      auto active = hn::And(status, usable);
      VF dx = gx, dy = gy;
      for (int it = 0; it < a.max_iterations && !hn::AllFalse(df, active); ++it) {
        const WindowPlace jp = PlaceWindow(Q, Q.stride, hn::Add(plx, dx), hn::Add(ply, dy), win);
        const auto left_border = hn::AndNot(jp.fits, active);
        if (l == 0) status = hn::AndNot(left_border, status);
        active = hn::And(active, jp.fits);
        SampleWindow<false>(Q.img, Q.stride, jp.off, jp.fx, jp.fy, win, j_w, scratch);
        VF ex = hn::Zero(df), ey = hn::Zero(df);
        for (int k = 0; k < ns; ++k) {
          const VF diff = hn::Sub(hn::Load(df, j_w + k * N), hn::Load(df, t_i + k * N));
          ex = hn::MulAdd(diff, hn::Load(df, t_x + k * N), ex);
          ey = hn::MulAdd(diff, hn::Load(df, t_y + k * N), ey);
        }
        const VF stx = hn::Mul(hn::Sub(hn::Mul(sxy, ey), hn::Mul(syy, ex)), inv);
        const VF sty = hn::Mul(hn::Sub(hn::Mul(sxy, ex), hn::Mul(sxx, ey)), inv);
        const auto finite = hn::And(hn::Lt(hn::Abs(stx), big), hn::Lt(hn::Abs(sty), big));
        if (l == 0) status = hn::AndNot(hn::AndNot(finite, active), status);
        active = hn::And(active, finite);
        dx = hn::IfThenElse(active, hn::Add(dx, stx), dx);
        dy = hn::IfThenElse(active, hn::Add(dy, sty), dy);
        active = hn::And(active, hn::Ge(hn::MulAdd(stx, stx, hn::Mul(sty, sty)), eps2));
      }
      if (l > 0) {
        gx = hn::Add(dx, dx);
        gy = hn::Add(dy, dy);
      } else {
        gx = dx;
        gy = dy;
      }
    }
    hn::Store(hn::Add(px, gx), df, ox);
    hn::Store(hn::Add(py, gy), df, oy);
    hn::Store(hn::VecFromMask(di, hn::RebindMask(di, status)), di, st);
    for (std::size_t i = 0; i < m; ++i) {
      a.to[b0 + i] = {ox[i], oy[i]};
      a.ok[b0 + i] = st[i] != 0 ? 1 : 0;
    }
  }
}

static void PatchNcc(const flow_detail::NccArgs& a) {
  const DF df;
  const std::size_t N = hn::Lanes(df);
  const int win = a.patch;
  const int ns = win * win;
  float* wa = a.ws;
  float* wb = wa + static_cast<std::size_t>(ns) * N;
  float* scratch = wb + 2 * static_cast<std::size_t>(ns) * N;
  alignas(64) float ax[flow_detail::kMaxLanes], ay[flow_detail::kMaxLanes];
  alignas(64) float bx[flow_detail::kMaxLanes], by[flow_detail::kMaxLanes];
  alignas(64) float out[flow_detail::kMaxLanes];
  const VF inv_n = hn::Set(df, 1.0f / static_cast<float>(ns));
  const VF big = hn::Set(df, 1e30f);
  for (std::size_t b0 = 0; b0 < a.count; b0 += N) {
    const std::size_t m = std::min(N, a.count - b0);
    for (std::size_t i = 0; i < N; ++i) {
      const std::size_t j = b0 + (i < m ? i : 0);
      ax[i] = a.pa[j].x;
      ay[i] = a.pa[j].y;
      bx[i] = a.pb[j].x;
      by[i] = a.pb[j].y;
    }
    const VF vax = hn::Load(df, ax), vay = hn::Load(df, ay), vbx = hn::Load(df, bx), vby = hn::Load(df, by);
    const auto finite = hn::And(hn::And(hn::Lt(hn::Abs(vax), big), hn::Lt(hn::Abs(vay), big)),
                                hn::And(hn::Lt(hn::Abs(vbx), big), hn::Lt(hn::Abs(vby), big)));
    const WindowPlace pa =
        PlaceWindow(a.a, a.a.stride, hn::IfThenElseZero(finite, vax), hn::IfThenElseZero(finite, vay), win);
    const WindowPlace pb =
        PlaceWindow(a.b, a.b.stride, hn::IfThenElseZero(finite, vbx), hn::IfThenElseZero(finite, vby), win);
    SampleWindow<false>(a.a.img, a.a.stride, pa.off, pa.fx, pa.fy, win, wa, scratch);
    SampleWindow<false>(a.b.img, a.b.stride, pb.off, pb.fx, pb.fy, win, wb, scratch);
    VF ma = hn::Zero(df), mb = hn::Zero(df);
    for (int k = 0; k < ns; ++k) {
      ma = hn::Add(ma, hn::Load(df, wa + k * N));
      mb = hn::Add(mb, hn::Load(df, wb + k * N));
    }
    ma = hn::Mul(ma, inv_n);
    mb = hn::Mul(mb, inv_n);
    VF saa = hn::Zero(df), sbb = hn::Zero(df), sab = hn::Zero(df);
    for (int k = 0; k < ns; ++k) {
      const VF va = hn::Sub(hn::Load(df, wa + k * N), ma);
      const VF vb = hn::Sub(hn::Load(df, wb + k * N), mb);
      saa = hn::MulAdd(va, va, saa);
      sbb = hn::MulAdd(vb, vb, sbb);
      sab = hn::MulAdd(va, vb, sab);
    }
    const VF den = hn::Mul(saa, sbb);
    const auto good = hn::And(hn::And(finite, hn::And(pa.fits, pb.fits)), hn::Gt(den, hn::Set(df, 1e-6f)));
    const VF ncc = hn::Div(sab, hn::Sqrt(hn::IfThenElse(good, den, hn::Set(df, 1.0f))));
    hn::Store(hn::IfThenElseZero(good, ncc), df, out);
    for (std::size_t i = 0; i < m; ++i) a.ncc[b0 + i] = out[i];
  }
}

}  // namespace ts::kernels::HWY_NAMESPACE
HWY_AFTER_NAMESPACE();

#if HWY_ONCE
namespace ts::kernels {
HWY_EXPORT(PyrVertical);
HWY_EXPORT(PyrHorizontal);
HWY_EXPORT(ScharrRow);
HWY_EXPORT(LkTrack);
HWY_EXPORT(PatchNcc);

using namespace flow_detail;

namespace {

[[nodiscard]] int reflect101(int i, int n) {
  if (n == 1) return 0;
  while (i < 0 || i >= n) {
    i = i < 0 ? -i : 2 * (n - 1) - i;
  }
  return i;
}

// Fills the border ring of a padded image whose interior (w x h) starts at (b, b).
void fill_border(Image<std::uint8_t>& img, int w, int h, int b) {
  for (int y = 0; y < h; ++y) {
    std::uint8_t* row = img.row(y + b) + b;
    for (int k = 1; k <= b; ++k) {
      row[-k] = row[reflect101(-k, w)];
      row[w - 1 + k] = row[reflect101(w - 1 + k, w)];
    }
  }
  const std::size_t bytes = static_cast<std::size_t>(w + 2 * b);
  for (int k = 1; k <= b; ++k) {
    std::memcpy(img.row(b - k), img.row(b + reflect101(-k, h)), bytes);
    std::memcpy(img.row(b + h - 1 + k), img.row(b + reflect101(h - 1 + k, h)), bytes);
  }
}

// Scalar versions of the row kernels (the specification; the SIMD rows match them bit for bit).
void pyr_vertical_ref(const std::uint8_t* s, std::ptrdiff_t stride, std::uint16_t* tmp, int count) {
  for (int c = 0; c < count; ++c) {
    tmp[c] = static_cast<std::uint16_t>(s[c - 2 * stride] + s[c + 2 * stride] + 4 * (s[c - stride] + s[c + stride]) +
                                        6 * s[c]);
  }
}
void pyr_horizontal_ref(const std::uint16_t* t, std::uint8_t* out, int width) {
  for (int x = 0; x < width; ++x) {
    const int i = 2 * x;
    out[x] = static_cast<std::uint8_t>((t[i - 2] + t[i + 2] + 4 * (t[i - 1] + t[i + 1]) + 6 * t[i] + 128) >> 8);
  }
}
void scharr_row_ref(const std::uint8_t* s, std::ptrdiff_t stride, std::int16_t* gx, std::int16_t* gy, int count) {
  const std::uint8_t* up = s - stride;
  const std::uint8_t* dn = s + stride;
  for (int c = 0; c < count; ++c) {
    gx[c] = static_cast<std::int16_t>(3 * (up[c + 1] - up[c - 1] + dn[c + 1] - dn[c - 1]) + 10 * (s[c + 1] - s[c - 1]));
    gy[c] = static_cast<std::int16_t>(3 * (dn[c - 1] - up[c - 1] + dn[c + 1] - up[c + 1]) + 10 * (dn[c] - up[c]));
  }
}

LevelPtrs level_ptrs(const PyramidLevel& l) {
  return {l.image.data(),  l.grad_x.data(),  l.grad_y.data(), l.image.stride_elements(), l.grad_x.stride_elements(),
          l.image.width(), l.image.height(), l.border};
}

void check_points(const char* what, std::size_t a, std::size_t b, std::size_t c) {
  if (a != b || a != c) {
    throw std::invalid_argument(std::string(what) + ": point spans differ in size (" + std::to_string(a) + ", " +
                                std::to_string(b) + ", " + std::to_string(c) + ")");
  }
}

void check_pair(const char* what, const Pyramid& p, const Pyramid& q) {
  if (p.empty() || q.empty())
    throw std::invalid_argument(std::string(what) + ": a pyramid is empty (build() it first)");
  if (p.width() != q.width() || p.height() != q.height()) {
    throw std::invalid_argument(std::string(what) + ": pyramids of different frame sizes (" +
                                std::to_string(p.width()) + "x" + std::to_string(p.height()) + " and " +
                                std::to_string(q.width()) + "x" + std::to_string(q.height()) + ")");
  }
}

void check_window(const char* what, const char* name, int w) {
  if (w < 3 || w > kMaxFlowWindow || w % 2 == 0) {
    throw std::invalid_argument(std::string(what) + ": " + name + " " + std::to_string(w) + " must be odd and in [3, " +
                                std::to_string(kMaxFlowWindow) + "]");
  }
}

void check_lk_params(const LucasKanadeParams& p) {
  check_window("lucas_kanade", "window", p.window);
  if (p.max_level < 0 || p.max_iterations < 1 || !(p.epsilon_px > 0.0f) || !(p.min_eigen >= 0.0f)) {
    throw std::invalid_argument(
        "lucas_kanade: max_level must be >= 0, max_iterations >= 1, epsilon_px > 0 and min_eigen >= 0");
  }
}

// ---- scalar reference sampling (same order as the SIMD lanes) ----
struct RefPlace {
  bool fits;
  std::ptrdiff_t off;
  float fx, fy;
};
RefPlace ref_place(const LevelPtrs& l, std::ptrdiff_t stride, float cx, float cy, int win) {
  const int half = win / 2;  // win is odd
  const float r = static_cast<float>(half);
  const float fl_x = std::floor(cx), fl_y = std::floor(cy);
  const float x0 = fl_x - r, y0 = fl_y - r;
  const bool fits = x0 >= window_lo(l) && y0 >= window_lo(l) && x0 <= window_hi_x(l, win) && y0 <= window_hi_y(l, win);
  if (!fits) return {false, 0, 0.0f, 0.0f};
  return {true, static_cast<std::ptrdiff_t>(y0) * stride + static_cast<std::ptrdiff_t>(x0), cx - fl_x, cy - fl_y};
}
template <typename T>
void ref_sample(const T* img, std::ptrdiff_t stride, const RefPlace& p, int win, float scale, float* out) {
  float hprev[kMaxFlowWindow], hcur[kMaxFlowWindow];
  for (int r = 0; r <= win; ++r) {
    const T* row = img + p.off + r * stride;
    for (int j = 0; j < win; ++j) {
      const float p0 = static_cast<float>(row[j]) * scale;  // scale: a power of two, exact
      const float p1 = static_cast<float>(row[j + 1]) * scale;
      hcur[j] = p.fx * (p1 - p0) + p0;
      if (r > 0) out[(r - 1) * win + j] = p.fy * (hcur[j] - hprev[j]) + hprev[j];
    }
    std::copy(hcur, hcur + win, hprev);
  }
}

bool finite_point(const Point2f& p) { return std::abs(p.x) < 1e30f && std::abs(p.y) < 1e30f; }

}  // namespace

// ---------------------------------------------------------------------------------------------
Pyramid::Pyramid(int max_levels, int border) : max_levels_(max_levels), border_(border) {
  if (max_levels < 0 || max_levels > 8) {
    throw std::invalid_argument("Pyramid: max_levels " + std::to_string(max_levels) + " must be in [0, 8]");
  }
  if (border < kMaxFlowWindow / 2 + 2 || border >= kMinLevelSide) {
    throw std::invalid_argument("Pyramid: border " + std::to_string(border) + " must be in [" +
                                std::to_string(kMaxFlowWindow / 2 + 2) + ", " + std::to_string(kMinLevelSide - 1) +
                                "]");
  }
}

PyramidLevel Pyramid::level(int l) const {
  if (l < 0 || l >= levels()) {
    throw std::out_of_range("Pyramid::level: level " + std::to_string(l) + " of " + std::to_string(levels()));
  }
  const Storage& s = levels_[static_cast<std::size_t>(l)];
  const int w = s.image.width() - 2 * border_, h = s.image.height() - 2 * border_;
  const auto b = static_cast<std::ptrdiff_t>(border_);
  return {ImageView<const std::uint8_t>::unchecked(s.image.data() + b * s.image.stride_bytes() + b, w, h,
                                                   s.image.stride_bytes()),
          ImageView<const std::int16_t>::unchecked(s.grad_x.data() + b * s.grad_x.stride_bytes() / 2 + b, w, h,
                                                   s.grad_x.stride_bytes()),
          ImageView<const std::int16_t>::unchecked(s.grad_y.data() + b * s.grad_y.stride_bytes() / 2 + b, w, h,
                                                   s.grad_y.stride_bytes()),
          border_};
}

void Pyramid::prepare(int width, int height) {
  std::vector<std::pair<int, int>> sizes{{width, height}};
  while (static_cast<int>(sizes.size()) <= max_levels_) {
    const int w = (sizes.back().first + 1) / 2, h = (sizes.back().second + 1) / 2;
    if (w < kMinLevelSide || h < kMinLevelSide) break;
    sizes.emplace_back(w, h);
  }
  bool same = sizes.size() == levels_.size();
  for (std::size_t i = 0; same && i < sizes.size(); ++i) {
    same = levels_[i].image.width() == sizes[i].first + 2 * border_ &&
           levels_[i].image.height() == sizes[i].second + 2 * border_;
  }
  if (same) return;
  row_tmp_.assign(static_cast<std::size_t>(width + 5 + 2 * kMaxLanes), 0);
  levels_.clear();
  levels_.resize(sizes.size());
  for (std::size_t i = 0; i < sizes.size(); ++i) {
    const int pw = sizes[i].first + 2 * border_, ph = sizes[i].second + 2 * border_;
    levels_[i].image.reset(pw, ph);
    levels_[i].grad_x.reset(pw, ph);
    levels_[i].grad_y.reset(pw, ph);
  }
}

void Pyramid::build(ImageView<const std::uint8_t> gray) { build_impl(gray, reference_forced()); }
void Pyramid::build_ref(ImageView<const std::uint8_t> gray) { build_impl(gray, true); }

void Pyramid::build_impl(ImageView<const std::uint8_t> gray, bool reference) {
  if (gray.channels() != 1 || gray.width() < kMinLevelSide || gray.height() < kMinLevelSide) {
    levels_.clear();
    throw std::invalid_argument("Pyramid::build: expected a 1-channel grey frame of at least " +
                                std::to_string(kMinLevelSide) + "x" + std::to_string(kMinLevelSide) + ", got " +
                                std::to_string(gray.width()) + "x" + std::to_string(gray.height()) + "x" +
                                std::to_string(gray.channels()));
  }
  prepare(gray.width(), gray.height());
  const int b = border_;
  for (std::size_t l = 0; l < levels_.size(); ++l) {
    Storage& s = levels_[l];
    const int w = s.image.width() - 2 * b, h = s.image.height() - 2 * b;
    if (l == 0) {
      for (int y = 0; y < h; ++y) std::memcpy(s.image.row(y + b) + b, gray.row(y), static_cast<std::size_t>(w));
    } else {
      const Storage& src = levels_[l - 1];
      const int sw = src.image.width() - 2 * b;
      // Vertical pass over source columns [-2, sw + 3), with room for one full vector past them.
      std::vector<std::uint16_t>& tmp = row_tmp_;  // sized in prepare()
      const std::ptrdiff_t sstride = src.image.stride_bytes();
      for (int y = 0; y < h; ++y) {
        const std::uint8_t* srow = src.image.data() + (2 * y + b) * sstride + b - 2;
        if (reference) {
          pyr_vertical_ref(srow, sstride, tmp.data(), sw + 5);
          pyr_horizontal_ref(tmp.data() + 2, s.image.row(y + b) + b, w);
        } else {
          HWY_DYNAMIC_DISPATCH(PyrVertical)(srow, sstride, tmp.data(), sw + 5);
          HWY_DYNAMIC_DISPATCH(PyrHorizontal)(tmp.data() + 2, s.image.row(y + b) + b, w);
        }
      }
    }
    fill_border(s.image, w, h, b);
    // Gradients over everything but the outermost ring of the padded level.
    const std::ptrdiff_t stride = s.image.stride_bytes();
    const int count = w + 2 * b - 2;
    for (int y = 1; y < h + 2 * b - 1; ++y) {
      const std::uint8_t* row = s.image.data() + y * stride + 1;
      std::int16_t* gx = s.grad_x.row(y) + 1;
      std::int16_t* gy = s.grad_y.row(y) + 1;
      if (reference) {
        scharr_row_ref(row, stride, gx, gy, count);
      } else {
        HWY_DYNAMIC_DISPATCH(ScharrRow)(row, stride, gx, gy, count);
      }
    }
  }
}

// 16 spare floats so that data() can start on a 64-byte boundary (the SIMD paths use aligned stores).
FlowWorkspace::FlowWorkspace() : buffer_(static_cast<std::size_t>(kWorkspaceFloats) + 16, 0.0f) {}

float* FlowWorkspace::data() noexcept {
  const auto addr = reinterpret_cast<std::uintptr_t>(buffer_.data());
  return buffer_.data() + ((64 - addr % 64) % 64) / sizeof(float);
}

namespace {
LkArgs make_lk_args(const Pyramid& prev, const Pyramid& next, std::span<const Point2f> from, std::span<Point2f> to,
                    std::span<std::uint8_t> ok, const LucasKanadeParams& p, float* ws) {
  LkArgs a{};
  a.top_level = std::min({p.max_level, prev.levels() - 1, next.levels() - 1});
  for (int l = 0; l <= a.top_level; ++l) {
    a.prev[l] = level_ptrs(prev.level(l));
    a.next[l] = level_ptrs(next.level(l));
  }
  a.from = from.data();
  a.to = to.data();
  a.ok = ok.data();
  a.count = from.size();
  a.window = p.window;
  a.max_iterations = p.max_iterations;
  a.epsilon_px = p.epsilon_px;
  a.min_eigen = p.min_eigen;
  a.ws = ws;
  return a;
}
}  // namespace

void lucas_kanade(const Pyramid& prev, const Pyramid& next, std::span<const Point2f> from, std::span<Point2f> to,
                  std::span<std::uint8_t> ok, const LucasKanadeParams& params, FlowWorkspace& ws) {
  if (reference_forced()) {
    lucas_kanade_ref(prev, next, from, to, ok, params);
    return;
  }
  check_pair("lucas_kanade", prev, next);
  check_points("lucas_kanade", from.size(), to.size(), ok.size());
  check_lk_params(params);
  if (from.empty()) return;
  HWY_DYNAMIC_DISPATCH(LkTrack)(make_lk_args(prev, next, from, to, ok, params, ws.data()));
}

void lucas_kanade_ref(const Pyramid& prev, const Pyramid& next, std::span<const Point2f> from, std::span<Point2f> to,
                      std::span<std::uint8_t> ok, const LucasKanadeParams& params) {
  check_pair("lucas_kanade", prev, next);
  check_points("lucas_kanade", from.size(), to.size(), ok.size());
  check_lk_params(params);
  const LkArgs a = make_lk_args(prev, next, from, to, ok, params, nullptr);
  const int win = params.window, ns = win * win;
  float t_i[kMaxSamples], t_x[kMaxSamples], t_y[kMaxSamples], j_w[kMaxSamples];
  const float eps2 = params.epsilon_px * params.epsilon_px;
  for (std::size_t i = 0; i < from.size(); ++i) {
    const Point2f p = from[i];
    bool status = finite_point(p);
    float gx = 0.0f, gy = 0.0f;
    for (int l = a.top_level; l >= 0 && status; --l) {
      const LevelPtrs& P = a.prev[l];
      const LevelPtrs& Q = a.next[l];
      const float s = 1.0f / static_cast<float>(1 << l);
      const float plx = p.x * s, ply = p.y * s;
      const RefPlace tp = ref_place(P, P.stride, plx, ply, win);
      const RefPlace tg = ref_place(P, P.gstride, plx, ply, win);
      float dx = gx, dy = gy;
      bool usable = tp.fits;
      float sxx = 0.0f, sxy = 0.0f, syy = 0.0f, det = 1.0f;
      if (usable) {
        ref_sample(P.img, P.stride, tp, win, 1.0f, t_i);
        ref_sample(P.gx, P.gstride, tg, win, kGradScale, t_x);
        ref_sample(P.gy, P.gstride, tg, win, kGradScale, t_y);
        for (int k = 0; k < ns; ++k) {
          sxx += t_x[k] * t_x[k];
          sxy += t_x[k] * t_y[k];
          syy += t_y[k] * t_y[k];
        }
        det = sxx * syy - sxy * sxy;
        const float dd = sxx - syy;
        const float eig2 = sxx + syy - std::sqrt(dd * dd + 4.0f * (sxy * sxy));
        usable = eig2 >= 2.0f * params.min_eigen * static_cast<float>(ns) && det > 1e-6f;
      }
      if (!usable && l == 0) status = false;
      const float inv = usable ? 1.0f / det : 0.0f;
      for (int it = 0; usable && status && it < params.max_iterations; ++it) {
        const RefPlace jp = ref_place(Q, Q.stride, plx + dx, ply + dy, win);
        if (!jp.fits) {
          if (l == 0) status = false;
          break;
        }
        ref_sample(Q.img, Q.stride, jp, win, 1.0f, j_w);
        float ex = 0.0f, ey = 0.0f;
        for (int k = 0; k < ns; ++k) {
          const float diff = j_w[k] - t_i[k];
          ex += diff * t_x[k];
          ey += diff * t_y[k];
        }
        const float stx = (sxy * ey - syy * ex) * inv;
        const float sty = (sxy * ex - sxx * ey) * inv;
        if (!(std::abs(stx) < 1e30f && std::abs(sty) < 1e30f)) {
          if (l == 0) status = false;
          break;
        }
        dx += stx;
        dy += sty;
        if (stx * stx + sty * sty < eps2) break;
      }
      gx = l > 0 ? dx + dx : dx;
      gy = l > 0 ? dy + dy : dy;
    }
    to[i] = {p.x + gx, p.y + gy};
    ok[i] = status ? 1 : 0;
  }
}

void patch_ncc(const Pyramid& a, const Pyramid& b, std::span<const Point2f> pa, std::span<const Point2f> pb, int patch,
               std::span<float> ncc, FlowWorkspace& ws) {
  if (reference_forced()) {
    patch_ncc_ref(a, b, pa, pb, patch, ncc);
    return;
  }
  check_pair("patch_ncc", a, b);
  check_points("patch_ncc", pa.size(), pb.size(), ncc.size());
  check_window("patch_ncc", "patch", patch);
  if (pa.empty()) return;
  HWY_DYNAMIC_DISPATCH(PatchNcc)
  (NccArgs{level_ptrs(a.level(0)), level_ptrs(b.level(0)), pa.data(), pb.data(), ncc.data(), pa.size(), patch,
           ws.data()});
}

void patch_ncc_ref(const Pyramid& a, const Pyramid& b, std::span<const Point2f> pa, std::span<const Point2f> pb,
                   int patch, std::span<float> ncc) {
  check_pair("patch_ncc", a, b);
  check_points("patch_ncc", pa.size(), pb.size(), ncc.size());
  check_window("patch_ncc", "patch", patch);
  const LevelPtrs la = level_ptrs(a.level(0)), lb = level_ptrs(b.level(0));
  const int ns = patch * patch;
  float wa[kMaxSamples], wb[kMaxSamples];
  for (std::size_t i = 0; i < pa.size(); ++i) {
    ncc[i] = 0.0f;
    if (!finite_point(pa[i]) || !finite_point(pb[i])) continue;
    const RefPlace ra = ref_place(la, la.stride, pa[i].x, pa[i].y, patch);
    const RefPlace rb = ref_place(lb, lb.stride, pb[i].x, pb[i].y, patch);
    if (!ra.fits || !rb.fits) continue;
    ref_sample(la.img, la.stride, ra, patch, 1.0f, wa);
    ref_sample(lb.img, lb.stride, rb, patch, 1.0f, wb);
    float ma = 0.0f, mb = 0.0f;
    for (int k = 0; k < ns; ++k) {
      ma += wa[k];
      mb += wb[k];
    }
    ma *= 1.0f / static_cast<float>(ns);
    mb *= 1.0f / static_cast<float>(ns);
    float saa = 0.0f, sbb = 0.0f, sab = 0.0f;
    for (int k = 0; k < ns; ++k) {
      const float va = wa[k] - ma, vb = wb[k] - mb;
      saa += va * va;
      sbb += vb * vb;
      sab += va * vb;
    }
    const float den = saa * sbb;
    if (den > 1e-6f) ncc[i] = sab / std::sqrt(den);
  }
}

}  // namespace ts::kernels
#endif  // HWY_ONCE
