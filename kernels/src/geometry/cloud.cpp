// Reprojection and normals: scalar references and Highway SIMD paths (see ts/kernels/geometry/cloud.hpp).
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

#include "ts/kernels/dispatch.hpp"
#include "ts/kernels/geometry/cloud.hpp"

#undef HWY_TARGET_INCLUDE
#define HWY_TARGET_INCLUDE "geometry/cloud.cpp"
#include <hwy/foreach_target.h>  // IWYU pragma: keep
#include <hwy/highway.h>

#ifndef TS_KERNELS_CLOUD_SHARED_
#define TS_KERNELS_CLOUD_SHARED_
namespace ts::kernels::cloud_detail {

inline constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();

inline void reproject_pixel(float d, int u, int v, const RectifiedCamera& c, float* out) {
  const float w = d + c.doffs;
  if (!(d >= 0.0f) || !(w > 0.0f)) {
    out[0] = out[1] = out[2] = kNaN;
    return;
  }
  const float z = c.f_px * c.baseline_m / w;
  out[0] = (static_cast<float>(u) - c.cx) * z / c.f_px;
  out[1] = (static_cast<float>(v) - c.cy) * z / c.f_px;
  out[2] = z;
}

// Derivative along one axis at p: central if both neighbours are valid, else one-sided.
inline bool derivative(const float* p, const float* minus, const float* plus, float* out) {
  const bool m = minus != nullptr && !std::isnan(minus[0]);
  const bool q = plus != nullptr && !std::isnan(plus[0]);
  const float* a = q ? plus : p;
  const float* b = m ? minus : p;
  if (!m && !q) {
    return false;
  }
  for (int k = 0; k < 3; ++k) {
    out[k] = a[k] - b[k];
  }
  return true;
}

inline void normal_pixel(const ImageView<const float>& xyz, int u, int v, int s, float* n) {
  const float* p = &xyz.at(u, v, 0);
  n[0] = n[1] = n[2] = kNaN;
  if (std::isnan(p[0])) {
    return;
  }
  const int w = xyz.width(), h = xyz.height();
  float du[3], dv[3];
  if (!derivative(p, u - s >= 0 ? &xyz.at(u - s, v, 0) : nullptr, u + s < w ? &xyz.at(u + s, v, 0) : nullptr, du) ||
      !derivative(p, v - s >= 0 ? &xyz.at(u, v - s, 0) : nullptr, v + s < h ? &xyz.at(u, v + s, 0) : nullptr, dv)) {
    return;
  }
  const float cx = du[1] * dv[2] - du[2] * dv[1];
  const float cy = du[2] * dv[0] - du[0] * dv[2];
  const float cz = du[0] * dv[1] - du[1] * dv[0];
  const float len = std::sqrt(cx * cx + cy * cy + cz * cz);
  if (!(len > 0.0f)) {
    return;
  }
  const float sign = (cx * p[0] + cy * p[1] + cz * p[2]) > 0.0f ? -1.0f : 1.0f;
  n[0] = sign * cx / len;
  n[1] = sign * cy / len;
  n[2] = sign * cz / len;
}

inline void check3(const char* what, int w1, int h1, int c1, int w2, int h2, int c2, int want1, int want2) {
  if (w1 != w2 || h1 != h2 || c1 != want1 || c2 != want2) {
    throw std::invalid_argument(std::string(what) + ": expected same-size views with " + std::to_string(want1) +
                                " and " + std::to_string(want2) + " channels, got " + std::to_string(w1) + "x" +
                                std::to_string(h1) + "x" + std::to_string(c1) + " and " + std::to_string(w2) + "x" +
                                std::to_string(h2) + "x" + std::to_string(c2));
  }
}

}  // namespace ts::kernels::cloud_detail
#endif

HWY_BEFORE_NAMESPACE();
namespace ts::kernels::HWY_NAMESPACE {
namespace hn = hwy::HWY_NAMESPACE;

static void ReprojectRows(const float* disp, std::ptrdiff_t ds, float* xyz, std::ptrdiff_t xs, int w, int h,
                          const RectifiedCamera& c) {
  for (int v = 0; v < h; ++v) {
    const float* drow = reinterpret_cast<const float*>(reinterpret_cast<const char*>(disp) + v * ds);
    float* out = reinterpret_cast<float*>(reinterpret_cast<char*>(xyz) + v * xs);
    int u = 0;
#if HWY_TARGET != HWY_SCALAR
    const hn::ScalableTag<float> df;
    const int n = static_cast<int>(hn::Lanes(df));
    const auto fb = hn::Set(df, c.f_px * c.baseline_m), f = hn::Set(df, c.f_px), cx = hn::Set(df, c.cx);
    const auto doffs = hn::Set(df, c.doffs), zero = hn::Zero(df);
    const auto y_num = hn::Set(df, static_cast<float>(v) - c.cy);
    const auto nan = hn::Set(df, cloud_detail::kNaN);
    for (; u + n <= w; u += n) {
      const auto d = hn::LoadU(df, drow + u);
      const auto wv = hn::Add(d, doffs);
      const auto valid = hn::And(hn::Ge(d, zero), hn::Gt(wv, zero));
      const auto z = hn::Div(fb, wv);
      const auto us = hn::Sub(hn::Iota(df, static_cast<float>(u)), cx);
      const auto x = hn::Div(hn::Mul(us, z), f);
      const auto y = hn::Div(hn::Mul(y_num, z), f);
      hn::StoreInterleaved3(hn::IfThenElse(valid, x, nan), hn::IfThenElse(valid, y, nan), hn::IfThenElse(valid, z, nan),
                            df, out + 3 * u);
    }
#endif
    for (; u < w; ++u) {
      cloud_detail::reproject_pixel(drow[u], u, v, c, out + 3 * u);
    }
  }
}

static void NormalRows(const float* xyz, std::ptrdiff_t xs, float* nrm, std::ptrdiff_t ns, int w, int h, int s) {
  const ImageView<const float> view = ImageView<const float>::unchecked(xyz, w, h, xs, 3);
  for (int v = 0; v < h; ++v) {
    float* out = reinterpret_cast<float*>(reinterpret_cast<char*>(nrm) + v * ns);
    int u = 0;
#if HWY_TARGET != HWY_SCALAR
    if (v >= s && v + s < h) {
      const hn::ScalableTag<float> df;
      const int n = static_cast<int>(hn::Lanes(df));
      const float* c = &view.at(0, v, 0);
      const float* up = &view.at(0, v - s, 0);
      const float* dn = &view.at(0, v + s, 0);
      const auto zero = hn::Zero(df), nan = hn::Set(df, cloud_detail::kNaN);
      for (u = s; u + n + s <= w; u += n) {
        hn::Vec<decltype(df)> px, py, pz, lx, ly, lz, rx, ry, rz, tx, ty, tz, bx, by, bz;
        hn::LoadInterleaved3(df, c + 3 * u, px, py, pz);
        hn::LoadInterleaved3(df, c + 3 * (u - s), lx, ly, lz);
        hn::LoadInterleaved3(df, c + 3 * (u + s), rx, ry, rz);
        hn::LoadInterleaved3(df, up + 3 * u, tx, ty, tz);
        hn::LoadInterleaved3(df, dn + 3 * u, bx, by, bz);
        // NaN != NaN: all five points valid where every x equals itself.
        const auto ok = hn::And(hn::And(hn::Eq(px, px), hn::And(hn::Eq(lx, lx), hn::Eq(rx, rx))),
                                hn::And(hn::Eq(tx, tx), hn::Eq(bx, bx)));
        if (!hn::AllTrue(df, ok)) {
          for (int k = 0; k < n; ++k) {
            cloud_detail::normal_pixel(view, u + k, v, s, out + 3 * (u + k));
          }
          continue;
        }
        const auto dux = hn::Sub(rx, lx), duy = hn::Sub(ry, ly), duz = hn::Sub(rz, lz);
        const auto dvx = hn::Sub(bx, tx), dvy = hn::Sub(by, ty), dvz = hn::Sub(bz, tz);
        const auto cx = hn::Sub(hn::Mul(duy, dvz), hn::Mul(duz, dvy));
        const auto cy = hn::Sub(hn::Mul(duz, dvx), hn::Mul(dux, dvz));
        const auto cz = hn::Sub(hn::Mul(dux, dvy), hn::Mul(duy, dvx));
        const auto len = hn::Sqrt(hn::Add(hn::Add(hn::Mul(cx, cx), hn::Mul(cy, cy)), hn::Mul(cz, cz)));
        const auto dot = hn::Add(hn::Add(hn::Mul(cx, px), hn::Mul(cy, py)), hn::Mul(cz, pz));
        const auto sign = hn::IfThenElse(hn::Gt(dot, zero), hn::Set(df, -1.0f), hn::Set(df, 1.0f));
        const auto good = hn::Gt(len, zero);
        const auto nx = hn::IfThenElse(good, hn::Div(hn::Mul(sign, cx), len), nan);
        const auto ny = hn::IfThenElse(good, hn::Div(hn::Mul(sign, cy), len), nan);
        const auto nz = hn::IfThenElse(good, hn::Div(hn::Mul(sign, cz), len), nan);
        hn::StoreInterleaved3(nx, ny, nz, df, out + 3 * u);
      }
      for (int k = 0; k < s; ++k) {  // left border columns
        cloud_detail::normal_pixel(view, k, v, s, out + 3 * k);
      }
    } else {
      u = 0;
    }
#endif
    for (; u < w; ++u) {
      cloud_detail::normal_pixel(view, u, v, s, out + 3 * u);
    }
  }
}

}  // namespace ts::kernels::HWY_NAMESPACE
HWY_AFTER_NAMESPACE();

#if HWY_ONCE
namespace ts::kernels {
HWY_EXPORT(ReprojectRows);
HWY_EXPORT(NormalRows);

void reproject_ref(ImageView<const float> disparity, const RectifiedCamera& cam, ImageView<float> xyz) {
  cloud_detail::check3("reproject", disparity.width(), disparity.height(), disparity.channels(), xyz.width(),
                       xyz.height(), xyz.channels(), 1, 3);
  for (int v = 0; v < disparity.height(); ++v) {
    for (int u = 0; u < disparity.width(); ++u) {
      cloud_detail::reproject_pixel(disparity.at(u, v), u, v, cam, &xyz.at(u, v, 0));
    }
  }
}

void reproject(ImageView<const float> disparity, const RectifiedCamera& cam, ImageView<float> xyz) {
  if (reference_forced()) {
    reproject_ref(disparity, cam, xyz);
    return;
  }
  cloud_detail::check3("reproject", disparity.width(), disparity.height(), disparity.channels(), xyz.width(),
                       xyz.height(), xyz.channels(), 1, 3);
  HWY_DYNAMIC_DISPATCH(ReprojectRows)
  (disparity.data(), disparity.stride_bytes(), xyz.data(), xyz.stride_bytes(), disparity.width(), disparity.height(),
   cam);
}

void normals_ref(ImageView<const float> xyz, int step, ImageView<float> out) {
  cloud_detail::check3("normals", xyz.width(), xyz.height(), xyz.channels(), out.width(), out.height(), out.channels(),
                       3, 3);
  if (step < 1) {
    throw std::invalid_argument("normals: step must be >= 1");
  }
  for (int v = 0; v < xyz.height(); ++v) {
    for (int u = 0; u < xyz.width(); ++u) {
      cloud_detail::normal_pixel(xyz, u, v, step, &out.at(u, v, 0));
    }
  }
}

void normals(ImageView<const float> xyz, int step, ImageView<float> out) {
  if (reference_forced()) {
    normals_ref(xyz, step, out);
    return;
  }
  cloud_detail::check3("normals", xyz.width(), xyz.height(), xyz.channels(), out.width(), out.height(), out.channels(),
                       3, 3);
  if (step < 1) {
    throw std::invalid_argument("normals: step must be >= 1");
  }
  HWY_DYNAMIC_DISPATCH(NormalRows)
  (xyz.data(), xyz.stride_bytes(), out.data(), out.stride_bytes(), xyz.width(), xyz.height(), step);
}

}  // namespace ts::kernels
#endif  // HWY_ONCE
