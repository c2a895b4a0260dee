// Robust sub-pixel surface points from an organised cloud (see ts/kernels/geometry/cloud.hpp).
#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "ts/kernels/geometry/cloud.hpp"

namespace ts::kernels {

std::optional<Vec3> surface_point(ImageView<const float> cloud, const RectifiedCamera& cam, float cx, float cy,
                                  int window, int min_points) {
  // Robust and sub-pixel: the median depth of the window's valid points (the value at the window's
  // centre pixel on a locally planar surface), moved to the sub-pixel centre with the median depth
  // slopes along u and v, then back-projected through the centre's ray. One missing or wild
  // disparity moves none of the three medians.
  if (window < 1 || window > 15 || window % 2 == 0 || min_points < 1 || cloud.channels() != 3) {
    throw std::invalid_argument("surface_point: window must be odd in [1, 15], min_points >= 1, the cloud 3-channel");
  }
  if (!std::isfinite(cx) || !std::isfinite(cy)) return std::nullopt;
  const int r = window / 2;
  const int u0 = static_cast<int>(std::lround(cx)), v0 = static_cast<int>(std::lround(cy));
  constexpr std::size_t kMax = 15 * 15;
  std::array<float, kMax> zs{}, du{}, dv{};
  std::size_t n = 0, nu = 0, nv = 0;
  auto depth = [&](int u, int v) {
    if (u < 0 || v < 0 || u >= cloud.width() || v >= cloud.height()) return std::numeric_limits<float>::quiet_NaN();
    const float* px = cloud.row(v) + 3 * u;
    const bool ok = std::isfinite(px[0]) && std::isfinite(px[1]) && std::isfinite(px[2]) && px[2] > 0.0f;
    return ok ? px[2] : std::numeric_limits<float>::quiet_NaN();
  };
  for (int v = v0 - r; v <= v0 + r; ++v) {
    for (int u = u0 - r; u <= u0 + r; ++u) {
      const float z = depth(u, v);
      if (!std::isfinite(z)) continue;
      zs[n++] = z;
      const float zu = u < u0 + r ? depth(u + 1, v) : std::numeric_limits<float>::quiet_NaN();
      const float zv = v < v0 + r ? depth(u, v + 1) : std::numeric_limits<float>::quiet_NaN();
      if (std::isfinite(zu)) du[nu++] = zu - z;
      if (std::isfinite(zv)) dv[nv++] = zv - z;
    }
  }
  if (n < static_cast<std::size_t>(min_points)) return std::nullopt;
  auto med = [](std::array<float, kMax>& a, std::size_t m) {
    if (m == 0) return 0.0;
    std::nth_element(a.begin(), a.begin() + static_cast<std::ptrdiff_t>(m / 2),
                     a.begin() + static_cast<std::ptrdiff_t>(m));
    return static_cast<double>(a[m / 2]);
  };
  const double z =
      med(zs, n) + med(du, nu) * (static_cast<double>(cx) - u0) + med(dv, nv) * (static_cast<double>(cy) - v0);
  if (!(z > 0.0) || !std::isfinite(z)) return std::nullopt;
  const auto f = static_cast<double>(cam.f_px);
  return Vec3((static_cast<double>(cx) - static_cast<double>(cam.cx)) * z / f,
              (static_cast<double>(cy) - static_cast<double>(cam.cy)) * z / f, z);
}

}  // namespace ts::kernels
