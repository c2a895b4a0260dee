#include "shading.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "ts/kernels/dispatch.hpp"

#undef HWY_TARGET_INCLUDE
#define HWY_TARGET_INCLUDE "shading.cpp"
#include <hwy/foreach_target.h>  // IWYU pragma: keep
#include <hwy/highway.h>

HWY_BEFORE_NAMESPACE();
namespace ts::hal::mock::detail::HWY_NAMESPACE {
namespace hn = hwy::HWY_NAMESPACE;

static void LightRowSimd(const LightRow& r) {
  const hn::ScalableTag<float> d;
  const int n = static_cast<int>(hn::Lanes(d));
  const auto zero = hn::Zero(d);
  const auto one = hn::Set(d, 1.0f);
  const auto lx = hn::Set(d, r.light[0]), ly = hn::Set(d, r.light[1]), lz = hn::Set(d, r.light[2]);
  const auto ray_y = hn::Set(d, r.ray_y), ray_y2 = hn::Set(d, r.ray_y * r.ray_y);
  const auto minus_one = hn::Set(d, -1.0f), two = hn::Set(d, 2.0f);
  const auto exposure = hn::Set(d, r.exposure), vig = hn::Set(d, r.vignetting), vk = hn::Set(d, r.vignette_k);
  const auto amb = hn::Set(d, r.ambient), diff_scale = hn::Set(d, 1.0f - r.ambient);
  const auto ref = hn::Set(d, r.ref_d2), cap = hn::Set(d, 1.6f), k255 = hn::Set(d, 255.0f);
  const auto step = hn::Set(d, r.dx * static_cast<float>(n));
  auto ray_x = hn::MulAdd(hn::Iota(d, 0.0f), hn::Set(d, r.dx), hn::Set(d, r.x0));
  int x = 0;
  for (; x + n <= r.width; x += n, ray_x = hn::Add(ray_x, step)) {
    const auto z = hn::LoadU(d, r.z + x);
    const auto rho2 = hn::MulAdd(ray_x, ray_x, ray_y2);
    const auto inv_len = hn::Div(minus_one, hn::Sqrt(hn::Add(rho2, one)));
    const auto vx = hn::Mul(ray_x, inv_len), vy = hn::Mul(ray_y, inv_len), vz = inv_len;
    const auto r2 = hn::Min(one, hn::Mul(rho2, vk));
    const auto gain = hn::Mul(exposure, hn::NegMulAdd(hn::Mul(vig, r2), hn::Sub(two, r2), one));
    auto nx = hn::LoadU(d, r.nx + x), ny = hn::LoadU(d, r.ny + x), nz = hn::LoadU(d, r.nz + x);
    const auto inv_n = hn::Div(one, hn::Sqrt(hn::MulAdd(nx, nx, hn::MulAdd(ny, ny, hn::Mul(nz, nz)))));
    const auto facing = hn::MulAdd(nx, vx, hn::MulAdd(ny, vy, hn::Mul(nz, vz)));
    const auto s = hn::IfThenElse(hn::Lt(facing, zero), hn::Neg(inv_n), inv_n);
    nx = hn::Mul(nx, s);
    ny = hn::Mul(ny, s);
    nz = hn::Mul(nz, s);
    auto Lx = hn::Sub(lx, hn::Mul(z, ray_x)), Ly = hn::Sub(ly, hn::Mul(z, ray_y)), Lz = hn::Sub(lz, z);
    const auto d2 = hn::MulAdd(Lx, Lx, hn::MulAdd(Ly, Ly, hn::Mul(Lz, Lz)));
    const auto inv_d = hn::Div(one, hn::Sqrt(d2));
    Lx = hn::Mul(Lx, inv_d);
    Ly = hn::Mul(Ly, inv_d);
    Lz = hn::Mul(Lz, inv_d);
    auto Hx = hn::Add(Lx, vx), Hy = hn::Add(Ly, vy), Hz = hn::Add(Lz, vz);
    const auto inv_h = hn::Div(one, hn::Sqrt(hn::MulAdd(Hx, Hx, hn::MulAdd(Hy, Hy, hn::Mul(Hz, Hz)))));
    const auto diffuse = hn::Max(zero, hn::MulAdd(nx, Lx, hn::MulAdd(ny, Ly, hn::Mul(nz, Lz))));
    auto c = hn::Mul(hn::Max(zero, hn::MulAdd(nx, Hx, hn::MulAdd(ny, Hy, hn::Mul(nz, Hz)))), inv_h);
    auto spec = one;
    for (int k = r.shininess; k > 0; k >>= 1) {
      if ((k & 1) != 0) {
        spec = hn::Mul(spec, c);
      }
      c = hn::Mul(c, c);
    }
    const auto falloff = hn::Min(cap, hn::Div(ref, d2));
    hn::StoreU(hn::Mul(gain, hn::MulAdd(hn::Mul(diffuse, falloff), diff_scale, amb)), d, r.diffuse + x);
    hn::StoreU(hn::Mul(gain, hn::Mul(k255, hn::Mul(spec, falloff))), d, r.highlight + x);
    if (r.normal_out != nullptr) {
      hn::StoreInterleaved3(nx, ny, nz, d, r.normal_out + 3 * x);
    }
  }
  if (x < r.width) {  // tail: the reference on the remaining pixels
    LightRow t = r;
    t.z += x;
    t.nx += x;
    t.ny += x;
    t.nz += x;
    t.width = r.width - x;
    t.x0 = r.x0 + static_cast<float>(x) * r.dx;
    t.diffuse += x;
    t.highlight += x;
    if (t.normal_out != nullptr) {
      t.normal_out += 3 * x;
    }
    light_row_ref(t);
  }
}

static void RasterTriangleSimd(const RasterTri& t) {
  const hn::ScalableTag<float> d;
  const hn::RebindToSigned<decltype(d)> di;
  const hn::Rebind<std::uint8_t, decltype(d)> d8;
  const int n = static_cast<int>(hn::Lanes(d));
  const auto zero = hn::Zero(d), one = hn::Set(d, 1.0f);
  const auto A0 = hn::Set(d, t.A0), A1 = hn::Set(d, t.A1);
  const auto iz0 = hn::Set(d, t.iz[0]), iz1 = hn::Set(d, t.iz[1]), iz2 = hn::Set(d, t.iz[2]);
  const auto label = hn::Set(di, static_cast<std::int32_t>(t.label));
  const auto izero = hn::Zero(di);
  const auto iota = hn::Iota(d, 0.0f);
  const bool narrow = t.x1 - t.x0 < n;  // one vector spans the whole bounding box: no row spans
  for (int y = t.y0; y <= t.y1; ++y) {
    int xs = t.x0, xe = t.x1;
    if (!narrow && !row_span(t, y, xs, xe)) {
      continue;
    }
    const auto fy = static_cast<float>(y);
    const auto R0 = hn::Set(d, t.B0 * fy + t.C0), R1 = hn::Set(d, t.B1 * fy + t.C1);
    const auto last = hn::Set(d, static_cast<float>(xe));
    const std::ptrdiff_t row = y * t.stride;
    for (int x = xs; x <= xe; x += n) {
      const auto fx = hn::Add(iota, hn::Set(d, static_cast<float>(x)));
      const auto w0 = hn::MulAdd(A0, fx, R0);
      const auto w1 = hn::MulAdd(A1, fx, R1);
      const auto w2 = hn::Sub(hn::Sub(one, w0), w1);
      auto m = hn::And(hn::And(hn::Ge(w0, zero), hn::Le(fx, last)), hn::And(hn::Ge(w1, zero), hn::Ge(w2, zero)));
      if (hn::AllFalse(d, m)) {
        continue;
      }
      const auto old_labels = hn::PromoteTo(di, hn::LoadU(d8, t.labels + row + x));
      if (t.fill_only) {
        m = hn::And(m, hn::RebindMask(d, hn::Eq(old_labels, izero)));
      }
      const auto z = hn::Div(one, hn::MulAdd(w0, iz0, hn::MulAdd(w1, iz1, hn::Mul(w2, iz2))));
      m = hn::And(m, hn::Lt(z, hn::LoadU(d, t.z + row + x)));
      if (hn::AllFalse(d, m)) {
        continue;
      }
      hn::BlendedStore(z, m, d, t.z + row + x);
      for (int a = 0; a < 5; ++a) {
        const auto v =
            hn::Mul(z, hn::MulAdd(w0, hn::Set(d, t.k[a][0]),
                                  hn::MulAdd(w1, hn::Set(d, t.k[a][1]), hn::Mul(w2, hn::Set(d, t.k[a][2])))));
        hn::BlendedStore(v, m, d, t.attr[a] + row + x);
      }
      // No masked byte store on every target: the loaded labels go back unchanged where not covered.
      hn::StoreU(hn::DemoteTo(d8, hn::IfThenElse(hn::RebindMask(di, m), label, old_labels)), d8, t.labels + row + x);
    }
  }
}

template <class D, class DI>
static void Bilinear(D d, DI di, const std::uint8_t* base, std::int32_t step, hn::Vec<D> x, hn::Vec<D> y,
                     hn::Vec<D> out[3]) {
  const auto xi = hn::ConvertTo(di, x), yi = hn::ConvertTo(di, y);  // x, y >= 0: truncation = floor
  const auto fx = hn::Sub(x, hn::ConvertTo(d, xi)), fy = hn::Sub(y, hn::ConvertTo(d, yi));
  const auto three = hn::Set(di, 3), vstep = hn::Set(di, step);
  const auto off = hn::Add(hn::Mul(yi, vstep), hn::Mul(xi, three));
  const auto mask8 = hn::Set(di, 0xFF);
  auto byte = [&](hn::Vec<DI> p, int shift) { return hn::ConvertTo(d, hn::And(hn::ShiftRightSame(p, shift), mask8)); };
  // Each row's two horizontal taps: [0..2] the left tap's B, G, R, [3..5] the right one's.
  hn::Vec<D> top[6], bottom[6];
#if HWY_TARGET == HWY_SCALAR
  const auto* base32 = reinterpret_cast<const std::int32_t*>(base);
  for (auto [row, o] : {std::pair{top, off}, std::pair{bottom, hn::Add(off, vstep)}}) {
    const auto left = hn::GatherOffset(di, base32, o), right = hn::GatherOffset(di, base32, hn::Add(o, three));
    for (int c = 0; c < 3; ++c) {
      row[c] = byte(left, 8 * c);
      row[3 + c] = byte(right, 8 * c);
    }
  }
#else
  // One 64-bit load per tap pair (B G R B G R and two spare bytes): half the gathered lanes of four
  // 32-bit gathers (shade 6.41 -> 5.92 ms, minimum of six alternating bench_render runs).
  const hn::Repartition<std::int64_t, DI> d64;
  const hn::Half<DI> dh;
  const auto* base64 = reinterpret_cast<const std::int64_t*>(base);
  for (auto [row, o] : {std::pair{top, off}, std::pair{bottom, hn::Add(off, vstep)}}) {
    const auto q0 = hn::BitCast(di, hn::GatherOffset(d64, base64, hn::PromoteTo(d64, hn::LowerHalf(dh, o))));
    const auto q1 = hn::BitCast(di, hn::GatherOffset(d64, base64, hn::PromoteTo(d64, hn::UpperHalf(dh, o))));
    const auto lo = hn::ConcatEven(di, q1, q0);  // bytes 0-3 of each pixel's load: B G R B'
    const auto hi = hn::ConcatOdd(di, q1, q0);   // bytes 4-7: G' R' - -
    row[0] = byte(lo, 0);
    row[1] = byte(lo, 8);
    row[2] = byte(lo, 16);
    row[3] = hn::ConvertTo(d, hn::BitCast(di, hn::ShiftRight<24>(hn::BitCast(hn::RebindToUnsigned<DI>(), lo))));
    row[4] = byte(hi, 0);
    row[5] = byte(hi, 8);
  }
#endif
  for (int c = 0; c < 3; ++c) {
    const auto t = hn::MulAdd(fx, hn::Sub(top[3 + c], top[c]), top[c]);
    const auto b = hn::MulAdd(fx, hn::Sub(bottom[3 + c], bottom[c]), bottom[c]);
    out[c] = hn::MulAdd(fy, hn::Sub(b, t), t);
  }
}

static void ColourRowSimd(const ColourRow& r) {
  const hn::ScalableTag<float> d;
  const hn::RebindToSigned<decltype(d)> di;
  const hn::Rebind<std::uint8_t, decltype(d)> d8;
  const int n = static_cast<int>(hn::Lanes(d));
  const auto zero = hn::Zero(d), half = hn::Set(d, 0.5f), k255 = hn::Set(d, 255.0f);
  const auto tw_max = hn::Set(d, r.tw - 1e-3f), th_max = hn::Set(d, r.th - 1e-3f);
  const auto tw = hn::Set(d, r.tw), th = hn::Set(d, r.th);
  const auto pw = hn::Set(d, r.pw), ph = hn::Set(d, r.ph), rep = hn::Set(d, r.platform_repeat);
  const std::uint8_t* tissue = r.tissue_texture;
  const std::uint8_t* platform = r.platform_texture;
  const auto tissue_step = static_cast<std::int32_t>(r.tissue_step);
  const auto platform_step = static_cast<std::int32_t>(r.platform_step);
  const auto l_tissue = hn::Set(di, 1), l_probe = hn::Set(di, 2), l_shaft = hn::Set(di, 4), l_platform = hn::Set(di, 5);
  const auto l_background = hn::Zero(di);
  const auto background = hn::Set(d, static_cast<float>(r.background));
  int x = 0;
  for (; x + n <= r.width; x += n) {
    const auto lab = hn::PromoteTo(di, hn::LoadU(d8, r.labels + x));
    const auto is_tissue = hn::RebindMask(d, hn::Eq(lab, l_tissue));
    const auto is_platform = hn::RebindMask(d, hn::Eq(lab, l_platform));
    const auto is_probe = hn::RebindMask(d, hn::Eq(lab, l_probe));
    const auto is_shaft = hn::RebindMask(d, hn::Eq(lab, l_shaft));
    const auto is_background = hn::RebindMask(d, hn::Eq(lab, l_background));
    hn::Vec<decltype(d)> albedo[3];
    for (int c = 0; c < 3; ++c) {
      albedo[c] = hn::IfThenElse(is_probe, hn::Set(d, r.probe_albedo[c]),
                                 hn::IfThenElseZero(is_shaft, hn::Set(d, r.shaft_albedo[c])));
    }
    auto ks = hn::IfThenElse(is_probe, hn::Set(d, r.probe_ks), hn::IfThenElseZero(is_shaft, hn::Set(d, r.shaft_ks)));
    const auto u = hn::LoadU(d, r.u + x), v = hn::LoadU(d, r.v + x);
    if (!hn::AllFalse(d, is_tissue)) {
      auto tx = hn::Mul(u, tw), ty = hn::Mul(v, th);
      tx = hn::IfThenElseZero(hn::Eq(tx, tx), hn::Min(hn::Max(tx, zero), tw_max));  // NaN -> 0
      ty = hn::IfThenElseZero(hn::Eq(ty, ty), hn::Min(hn::Max(ty, zero), th_max));
      hn::Vec<decltype(d)> texel[3];
      Bilinear(d, di, tissue, tissue_step, tx, ty, texel);
      for (int c = 0; c < 3; ++c) {
        albedo[c] = hn::IfThenElse(is_tissue, texel[c], albedo[c]);
      }
      ks = hn::IfThenElse(is_tissue, hn::Set(d, r.tissue_ks), ks);
    }
    if (!hn::AllFalse(d, is_platform)) {
      auto su = hn::Mul(u, rep), sv = hn::Mul(v, rep);
      su = hn::IfThenElseZero(hn::Eq(su, su), hn::Sub(su, hn::Floor(su)));
      sv = hn::IfThenElseZero(hn::Eq(sv, sv), hn::Sub(sv, hn::Floor(sv)));
      const auto tx = hn::Min(hn::Mul(su, pw), hn::Set(d, r.pw - 1e-3f));
      const auto ty = hn::Min(hn::Mul(sv, ph), hn::Set(d, r.ph - 1e-3f));
      hn::Vec<decltype(d)> texel[3];
      Bilinear(d, di, platform, platform_step, hn::Max(tx, zero), hn::Max(ty, zero), texel);
      for (int c = 0; c < 3; ++c) {
        albedo[c] = hn::IfThenElse(is_platform, texel[c], albedo[c]);
      }
      ks = hn::IfThenElse(is_platform, hn::Set(d, r.platform_ks), ks);
    }
    const auto dif = hn::LoadU(d, r.diffuse + x);
    const auto hl = hn::Mul(ks, hn::LoadU(d, r.highlight + x));
    hn::Vec<decltype(d8)> ch[3];
    for (int c = 0; c < 3; ++c) {
      auto value = hn::Min(hn::Max(hn::Add(hn::MulAdd(albedo[c], dif, hl), half), zero), k255);
      value = hn::IfThenElse(is_background, background, hn::IfThenElseZero(hn::Eq(value, value), value));
      ch[c] = hn::DemoteTo(d8, hn::ConvertTo(di, value));
    }
    hn::StoreInterleaved3(ch[0], ch[1], ch[2], d8, r.out + 3 * x);
  }
  if (x < r.width) {
    ColourRow t = r;
    t.labels += x;
    t.u += x;
    t.v += x;
    t.diffuse += x;
    t.highlight += x;
    t.width = r.width - x;
    t.out += 3 * x;
    colour_row_ref(t);
  }
}

static void MarkerRowSimd(const MarkerRow& r) {
  const hn::ScalableTag<float> d;
  const hn::RebindToSigned<decltype(d)> di;
  const hn::Rebind<std::uint8_t, decltype(d)> d8;
  const int n = static_cast<int>(hn::Lanes(d));
  const auto zero = hn::Zero(d), one = hn::Set(d, 1.0f), half = hn::Set(d, 0.5f), k255 = hn::Set(d, 255.0f);
  const auto sp = hn::Set(d, r.spacing), radius = hn::Set(d, r.radius), inv_f = hn::Set(d, r.inv_f);
  const auto bias = hn::Set(d, 8.5f);
  const auto eight = hn::Set(di, 8), ione = hn::Set(di, 1);
  const auto last_row = hn::Set(di, r.rows - 1), last_col = hn::Set(di, r.cols - 1), izero = hn::Zero(di);
  const auto marker = hn::Set(di, r.marker_label);
  auto nearest = [&](hn::Vec<decltype(d)> q) { return hn::Sub(hn::ConvertTo(di, hn::Add(q, bias)), eight); };
  int x = r.x0;
  for (; x + n <= r.x1; x += n) {
    const auto is_marker = hn::RebindMask(d, hn::Eq(hn::PromoteTo(di, hn::LoadU(d8, r.labels + x)), marker));
    if (hn::AllFalse(d, is_marker)) {
      continue;
    }
    const auto u = hn::LoadU(d, r.u + x), v = hn::LoadU(d, r.v + x);
    const auto i0 = hn::Min(hn::Max(nearest(hn::Div(v, sp)), izero), last_row);
    auto best = hn::Set(d, 1e9f);
    for (int di_row = -1; di_row <= 1; ++di_row) {  // rows clamped to the lattice: repeats change no minimum
      const auto i = hn::Min(hn::Max(hn::Add(i0, hn::Set(di, di_row)), izero), last_row);
      const auto off = hn::ConvertTo(d, hn::And(i, ione));
      const auto j = hn::Min(hn::Max(nearest(hn::Mul(hn::Sub(hn::Div(u, sp), off), half)), izero), last_col);
      const auto ddx = hn::Sub(u, hn::Mul(hn::Add(hn::Add(hn::ConvertTo(d, j), hn::ConvertTo(d, j)), off), sp));
      const auto ddy = hn::Sub(v, hn::Mul(hn::ConvertTo(d, i), sp));
      best = hn::Min(best, hn::Add(hn::Mul(ddx, ddx), hn::Mul(ddy, ddy)));
    }
    const auto footprint = hn::Mul(hn::LoadU(d, r.z + x), inv_f);
    const auto cover = hn::Min(hn::Max(hn::Add(hn::Div(hn::Sub(radius, hn::Sqrt(best)), footprint), half), zero), one);
    const auto albedo = hn::Sub(hn::Set(d, 235.0f), hn::Mul(cover, hn::Set(d, 235.0f - 22.0f)));
    const auto lit = hn::Add(hn::Add(hn::Mul(albedo, hn::LoadU(d, r.diffuse + x)),
                                     hn::Mul(hn::Set(d, 0.12f), hn::LoadU(d, r.highlight + x))),
                             half);
    const auto grey = hn::DemoteTo(d8, hn::ConvertTo(di, hn::Min(hn::Max(lit, zero), k255)));
    hn::Vec<decltype(d8)> b, g, red;
    hn::LoadInterleaved3(d8, r.out + 3 * x, b, g, red);
    const auto m8 = hn::Eq(hn::LoadU(d8, r.labels + x), hn::Set(d8, r.marker_label));
    hn::StoreInterleaved3(hn::IfThenElse(m8, grey, b), hn::IfThenElse(m8, grey, g), hn::IfThenElse(m8, grey, red), d8,
                          r.out + 3 * x);
  }
  if (x < r.x1) {
    MarkerRow t = r;
    t.x0 = x;
    marker_row_ref(t);
  }
}

static void TruthRowSimd(const TruthRow& r) {
  const hn::ScalableTag<float> d;
  const hn::RebindToSigned<decltype(d)> di;
  const hn::Rebind<std::uint8_t, decltype(d)> d8;
  const int n = static_cast<int>(hn::Lanes(d));
  const auto nan = hn::Set(d, std::numeric_limits<float>::quiet_NaN());
  const auto inf = hn::Set(d, std::numeric_limits<float>::infinity());
  const auto fb = hn::Set(d, r.fb);
  const auto izero = hn::Zero(di);
  int x = 0;
  for (; x + n <= r.width; x += n) {
    const auto miss = hn::RebindMask(d, hn::Eq(hn::PromoteTo(di, hn::LoadU(d8, r.labels_left + x)), izero));
    const auto zl = hn::LoadU(d, r.z_left + x), zr = hn::LoadU(d, r.z_right + x);
    hn::StoreU(hn::IfThenElse(miss, nan, zl), d, r.depth_left + x);
    hn::StoreU(hn::IfThenElse(miss, nan, hn::Div(fb, zl)), d, r.disparity + x);
    // z is +inf where nothing was hit and never NaN: |z| < inf is "finite".
    hn::StoreU(hn::IfThenElse(hn::Lt(hn::Abs(zr), inf), zr, nan), d, r.depth_right + x);
    if (!hn::AllFalse(d, miss)) {
      hn::Vec<decltype(d)> nx, ny, nz;
      hn::LoadInterleaved3(d, r.normals + 3 * x, nx, ny, nz);
      hn::StoreInterleaved3(hn::IfThenElse(miss, nan, nx), hn::IfThenElse(miss, nan, ny), hn::IfThenElse(miss, nan, nz),
                            d, r.normals + 3 * x);
    }
  }
  if (x < r.width) {
    TruthRow t = r;
    t.z_left += x;
    t.z_right += x;
    t.labels_left += x;
    t.width = r.width - x;
    t.depth_left += x;
    t.depth_right += x;
    t.disparity += x;
    t.normals += 3 * x;
    truth_row_ref(t);
  }
}

static void AddNoiseSimd(std::uint8_t* p, const std::int8_t* noise, std::size_t n) {
  const hn::ScalableTag<std::int16_t> d16;
  const hn::Rebind<std::uint8_t, decltype(d16)> d8;
  const hn::Rebind<std::int8_t, decltype(d16)> ds8;
  const std::size_t lanes = hn::Lanes(d16);
  std::size_t i = 0;
  for (; i + lanes <= n; i += lanes) {
    const auto v = hn::Add(hn::PromoteTo(d16, hn::LoadU(d8, p + i)), hn::PromoteTo(d16, hn::LoadU(ds8, noise + i)));
    hn::StoreU(hn::DemoteTo(d8, v), d8, p + i);  // saturating
  }
  for (; i < n; ++i) {
    const int v = p[i] + noise[i];
    p[i] = static_cast<std::uint8_t>(v < 0 ? 0 : (v > 255 ? 255 : v));
  }
}

}  // namespace ts::hal::mock::detail::HWY_NAMESPACE
HWY_AFTER_NAMESPACE();

#if HWY_ONCE
namespace ts::hal::mock::detail {
HWY_EXPORT(LightRowSimd);
HWY_EXPORT(RasterTriangleSimd);
HWY_EXPORT(ColourRowSimd);
HWY_EXPORT(AddNoiseSimd);
HWY_EXPORT(MarkerRowSimd);
HWY_EXPORT(TruthRowSimd);

namespace {
void bilinear_ref(const std::uint8_t* tex, std::ptrdiff_t step, float x, float y, float out[3]) {
  const int xi = static_cast<int>(x), yi = static_cast<int>(y);
  const float fx = x - static_cast<float>(xi), fy = y - static_cast<float>(yi);
  const std::uint8_t* p0 = tex + yi * step + 3 * xi;
  const std::uint8_t* p1 = p0 + step;
  for (int c = 0; c < 3; ++c) {
    const float c00 = p0[c], c01 = p0[3 + c], c10 = p1[c], c11 = p1[3 + c];
    const float top = fx * (c01 - c00) + c00;
    const float bottom = fx * (c11 - c10) + c10;
    out[c] = fy * (bottom - top) + top;
  }
}
}  // namespace

void colour_row_ref(const ColourRow& r) {
  for (int x = 0; x < r.width; ++x) {
    float albedo[3] = {0.0f, 0.0f, 0.0f};
    float ks = 0.0f;
    switch (r.labels[x]) {
      case 0:
        r.out[3 * x] = r.out[3 * x + 1] = r.out[3 * x + 2] = r.background;
        continue;
      case 1: {
        float u = r.u[x] * r.tw, v = r.v[x] * r.th;
        u = u == u ? std::min(std::max(u, 0.0f), r.tw - 1e-3f) : 0.0f;
        v = v == v ? std::min(std::max(v, 0.0f), r.th - 1e-3f) : 0.0f;
        bilinear_ref(r.tissue_texture, r.tissue_step, u, v, albedo);
        ks = r.tissue_ks;
        break;
      }
      case 2:
        std::copy(r.probe_albedo, r.probe_albedo + 3, albedo);
        ks = r.probe_ks;
        break;
      case 4:
        std::copy(r.shaft_albedo, r.shaft_albedo + 3, albedo);
        ks = r.shaft_ks;
        break;
      case 5: {
        float su = r.u[x] * r.platform_repeat, sv = r.v[x] * r.platform_repeat;
        su = su == su ? su - std::floor(su) : 0.0f;
        sv = sv == sv ? sv - std::floor(sv) : 0.0f;
        bilinear_ref(r.platform_texture, r.platform_step, std::max(0.0f, std::min(su * r.pw, r.pw - 1e-3f)),
                     std::max(0.0f, std::min(sv * r.ph, r.ph - 1e-3f)), albedo);
        ks = r.platform_ks;
        break;
      }
      default:
        continue;  // the marker: the caller's
    }
    const float dif = r.diffuse[x], hl = ks * r.highlight[x];
    for (int c = 0; c < 3; ++c) {
      float value = std::min(std::max(albedo[c] * dif + hl + 0.5f, 0.0f), 255.0f);
      value = value == value ? value : 0.0f;
      r.out[3 * x + c] = static_cast<std::uint8_t>(static_cast<int>(value));
    }
  }
}

void colour_row(const ColourRow& r) {
  if (kernels::reference_forced()) {
    colour_row_ref(r);
    return;
  }
  HWY_DYNAMIC_DISPATCH(ColourRowSimd)(r);
}

void truth_row_ref(const TruthRow& r) {
  const float nan = std::numeric_limits<float>::quiet_NaN();
  for (int x = 0; x < r.width; ++x) {
    const bool hit = r.labels_left[x] != 0;
    r.depth_left[x] = hit ? r.z_left[x] : nan;
    r.depth_right[x] = std::isfinite(r.z_right[x]) ? r.z_right[x] : nan;
    r.disparity[x] = hit ? r.fb / r.z_left[x] : nan;
    if (!hit) {
      r.normals[3 * x] = r.normals[3 * x + 1] = r.normals[3 * x + 2] = nan;
    }
  }
}

void truth_row(const TruthRow& r) {
  if (kernels::reference_forced()) {
    truth_row_ref(r);
    return;
  }
  HWY_DYNAMIC_DISPATCH(TruthRowSimd)(r);
}

void marker_row_ref(const MarkerRow& r) {
  // Nearest integer of x > -8 without a libm call.
  auto nearest = [](float x) { return static_cast<int>(x + 8.5f) - 8; };
  for (int x = r.x0; x < r.x1; ++x) {
    if (r.labels[x] != r.marker_label) {
      continue;
    }
    const float u = r.u[x], v = r.v[x];
    float best = 1e9f;
    const int i0 = std::clamp(nearest(v / r.spacing), 0, r.rows - 1);
    for (int i = std::max(0, i0 - 1); i <= std::min(r.rows - 1, i0 + 1); ++i) {
      const auto off = static_cast<float>(i % 2);
      const int j = std::clamp(nearest((u / r.spacing - off) * 0.5f), 0, r.cols - 1);
      const float ddx = u - (2.0f * static_cast<float>(j) + off) * r.spacing;
      const float ddy = v - static_cast<float>(i) * r.spacing;
      best = std::min(best, ddx * ddx + ddy * ddy);
    }
    const float footprint = r.z[x] * r.inv_f;
    const float cover = std::clamp((r.radius - std::sqrt(best)) / footprint + 0.5f, 0.0f, 1.0f);
    const float albedo = 235.0f - cover * (235.0f - 22.0f);
    const float value = std::clamp(albedo * r.diffuse[x] + 0.12f * r.highlight[x] + 0.5f, 0.0f, 255.0f);
    r.out[3 * x] = r.out[3 * x + 1] = r.out[3 * x + 2] = static_cast<std::uint8_t>(value);
  }
}

void marker_row(const MarkerRow& r) {
  if (kernels::reference_forced()) {
    marker_row_ref(r);
    return;
  }
  HWY_DYNAMIC_DISPATCH(MarkerRowSimd)(r);
}

void add_noise_bytes(std::uint8_t* p, const std::int8_t* noise, std::size_t n) {
  if (kernels::reference_forced()) {
    for (std::size_t i = 0; i < n; ++i) {
      const int v = p[i] + noise[i];
      p[i] = static_cast<std::uint8_t>(std::clamp(v, 0, 255));
    }
    return;
  }
  HWY_DYNAMIC_DISPATCH(AddNoiseSimd)(p, noise, n);
}

void light_row_ref(const LightRow& r) {
  for (int x = 0; x < r.width; ++x) {
    const float rx = r.x0 + static_cast<float>(x) * r.dx;
    const float z = r.z[x];
    const float rho2 = rx * rx + r.ray_y * r.ray_y;
    const float inv_len = -1.0f / std::sqrt(rho2 + 1.0f);
    const float v[3] = {rx * inv_len, r.ray_y * inv_len, inv_len};
    const float r2 = std::min(1.0f, rho2 * r.vignette_k);
    const float gain = r.exposure * (1.0f - r.vignetting * r2 * (2.0f - r2));
    float nx = r.nx[x], ny = r.ny[x], nz = r.nz[x];
    float inv_n = 1.0f / std::sqrt(nx * nx + ny * ny + nz * nz);
    if (nx * v[0] + ny * v[1] + nz * v[2] < 0.0f) {
      inv_n = -inv_n;
    }
    nx *= inv_n;
    ny *= inv_n;
    nz *= inv_n;
    float Lx = r.light[0] - z * rx, Ly = r.light[1] - z * r.ray_y, Lz = r.light[2] - z;
    const float d2 = Lx * Lx + Ly * Ly + Lz * Lz;
    const float inv_d = 1.0f / std::sqrt(d2);
    Lx *= inv_d;
    Ly *= inv_d;
    Lz *= inv_d;
    const float Hx = Lx + v[0], Hy = Ly + v[1], Hz = Lz + v[2];
    const float inv_h = 1.0f / std::sqrt(Hx * Hx + Hy * Hy + Hz * Hz);
    const float diffuse = std::max(0.0f, nx * Lx + ny * Ly + nz * Lz);
    float c = std::max(0.0f, nx * Hx + ny * Hy + nz * Hz) * inv_h;
    float spec = 1.0f;
    for (int k = r.shininess; k > 0; k >>= 1) {
      if ((k & 1) != 0) {
        spec *= c;
      }
      c *= c;
    }
    const float falloff = std::min(1.6f, r.ref_d2 / d2);
    r.diffuse[x] = gain * (diffuse * falloff * (1.0f - r.ambient) + r.ambient);
    r.highlight[x] = gain * (255.0f * (spec * falloff));
    if (r.normal_out != nullptr) {
      r.normal_out[3 * x] = nx;
      r.normal_out[3 * x + 1] = ny;
      r.normal_out[3 * x + 2] = nz;
    }
  }
}

void light_row(const LightRow& r) {
  if (kernels::reference_forced()) {
    light_row_ref(r);
    return;
  }
  HWY_DYNAMIC_DISPATCH(LightRowSimd)(r);
}

void raster_triangle_ref(const RasterTri& t) {
  for (int y = t.y0; y <= t.y1; ++y) {
    int xs = 0, xe = 0;
    if (!row_span(t, y, xs, xe)) {
      continue;
    }
    const auto fy = static_cast<float>(y);
    const float R0 = t.B0 * fy + t.C0, R1 = t.B1 * fy + t.C1;
    const std::ptrdiff_t row = y * t.stride;
    for (int x = xs; x <= xe; ++x) {
      const auto fx = static_cast<float>(x);
      const float w0 = t.A0 * fx + R0;
      const float w1 = t.A1 * fx + R1;
      const float w2 = 1.0f - w0 - w1;
      if (!(w0 >= 0.0f && w1 >= 0.0f && w2 >= 0.0f) || (t.fill_only && t.labels[row + x] != 0)) {
        continue;
      }
      const float z = 1.0f / (w0 * t.iz[0] + (w1 * t.iz[1] + w2 * t.iz[2]));
      if (!(z < t.z[row + x])) {
        continue;
      }
      t.z[row + x] = z;
      for (int a = 0; a < 5; ++a) {
        t.attr[a][row + x] = z * (w0 * t.k[a][0] + (w1 * t.k[a][1] + w2 * t.k[a][2]));
      }
      t.labels[row + x] = t.label;
    }
  }
}

void raster_triangle(const RasterTri& t) {
  if (kernels::reference_forced()) {
    raster_triangle_ref(t);
    return;
  }
  HWY_DYNAMIC_DISPATCH(RasterTriangleSimd)(t);
}

}  // namespace ts::hal::mock::detail
#endif
