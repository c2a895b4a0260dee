#include <catch2/catch.hpp>
#include <cmath>
#include <limits>
#include <random>

#include "ts/kernels/dispatch.hpp"
#include "ts/kernels/geometry/cloud.hpp"

using namespace ts::kernels;
using ts::Image;

namespace {

const RectifiedCamera kCam{630.0f, 360.0f, 288.0f, 0.00414f, 0.0f};

// Disparity of the plane n . P = c seen by kCam (exact ray-plane intersection per pixel).
Image<float> plane_disparity(int w, int h, const float n[3], float c) {
  Image<float> d(w, h);
  for (int v = 0; v < h; ++v) {
    for (int u = 0; u < w; ++u) {
      const float rx = (static_cast<float>(u) - kCam.cx) / kCam.f_px,
                  ry = (static_cast<float>(v) - kCam.cy) / kCam.f_px;
      const float z = c / (n[0] * rx + n[1] * ry + n[2]);
      d.at(u, v) = kCam.f_px * kCam.baseline_m / z;
    }
  }
  return d;
}

bool close(float a, float b, float tol) { return (std::isnan(a) && std::isnan(b)) || std::abs(a - b) <= tol; }

}  // namespace

TEST_CASE("Reprojection and normals of a tilted plane", "[kernels][geometry][cloud]") {
  const float len = std::sqrt(0.2f * 0.2f + 0.1f * 0.1f + 1.0f);
  const float n[3] = {0.2f / len, -0.1f / len, -1.0f / len};  // facing the camera
  const float c = -0.07f / len;                               // about 70 mm away
  Image<float> d = plane_disparity(101, 77, n, c);
  d.at(50, 40) = -1.0f;  // a hole
  Image<float> xyz(101, 77, 3), nrm(101, 77, 3);
  reproject(d.cview(), kCam, xyz);
  normals(xyz.cview(), 2, nrm);
  CHECK(std::isnan(xyz.at(50, 40, 0)));
  for (int v = 0; v < 77; v += 5) {
    for (int u = 0; u < 101; u += 5) {
      if (u == 50 && v == 40) {
        continue;
      }
      const float* P = &xyz.at(u, v, 0);
      INFO(u << "," << v);
      CHECK(n[0] * P[0] + n[1] * P[1] + n[2] * P[2] == Approx(c).margin(1e-6));  // on the plane
      const float* N = &nrm.at(u, v, 0);
      CHECK(N[0] == Approx(n[0]).margin(1e-3));
      CHECK(N[1] == Approx(n[1]).margin(1e-3));
      CHECK(N[2] == Approx(n[2]).margin(1e-3));
    }
  }
  // Next to the hole the derivative is one-sided, still the plane's normal.
  CHECK(nrm.at(52, 40, 2) == Approx(n[2]).margin(1e-3));
  CHECK(nrm.at(50, 42, 0) == Approx(n[0]).margin(1e-3));
}

TEST_CASE("Reprojection and normals: every SIMD target agrees with the reference", "[kernels][geometry][cloud]") {
  std::mt19937 rng(9);
  std::uniform_real_distribution<float> disp(20.0f, 60.0f);
  std::uniform_int_distribution<int> hole(0, 9);
  for (const int w : {5, 17, 64, 131}) {
    Image<float> d(w, 23);
    for (int v = 0; v < 23; ++v) {
      for (int u = 0; u < w; ++u) {
        d.at(u, v) = hole(rng) == 0 ? -1.0f : disp(rng);
      }
    }
    Image<float> xyz_ref(w, 23, 3), nrm_ref(w, 23, 3);
    reproject_ref(d.cview(), kCam, xyz_ref);
    normals_ref(xyz_ref.cview(), 3, nrm_ref);
    for (const auto& t : simd_targets()) {
      INFO("target " << t.name << " width " << w);
      const ScopedTarget only(t.id);
      Image<float> xyz(w, 23, 3), nrm(w, 23, 3);
      reproject(d.cview(), kCam, xyz);
      normals(xyz_ref.cview(), 3, nrm);
      int bad = 0;
      for (int v = 0; v < 23; ++v) {
        for (int k = 0; k < 3 * w; ++k) {
          const float a = xyz.row(v)[k], b = xyz_ref.row(v)[k];
          bad += close(a, b, 1e-5f * std::max(1.0f, std::abs(b))) ? 0 : 1;
          bad += close(nrm.row(v)[k], nrm_ref.row(v)[k], 1e-5f) ? 0 : 1;
        }
      }
      CHECK(bad == 0);
    }
  }
  Image<float> d(4, 4), wrong(4, 4);
  CHECK_THROWS_AS(reproject(d.cview(), kCam, wrong), std::invalid_argument);
}

TEST_CASE("surface_point: sub-pixel exact on a tilted plane, robust to a wild and a missing point",
          "[kernels][geometry]") {
  const ts::kernels::RectifiedCamera cam{600.0f, 30.0f, 20.0f, 0.004f, 0.0f};
  ts::Image<float> xyz(64, 48, 3);
  // Plane z = 0.07 + 0.2 x (metres), sampled through every pixel's ray.
  auto ray_depth = [](double rx) { return 0.07 / (1.0 - 0.2 * rx); };
  for (int v = 0; v < 48; ++v) {
    for (int u = 0; u < 64; ++u) {
      const double rx = (u - 30.0) / 600.0, ry = (v - 20.0) / 600.0, z = ray_depth(rx);
      xyz.at(u, v, 0) = static_cast<float>(rx * z);
      xyz.at(u, v, 1) = static_cast<float>(ry * z);
      xyz.at(u, v, 2) = static_cast<float>(z);
    }
  }
  const double u = 31.37, v = 22.81;
  const double rx = (u - 30.0) / 600.0, ry = (v - 20.0) / 600.0, z = ray_depth(rx);
  xyz.at(32, 23, 2) = 0.2f;  // a wild depth
  xyz.at(30, 22, 2) = std::numeric_limits<float>::quiet_NaN();
  const auto p = ts::kernels::surface_point(xyz.cview(), cam, static_cast<float>(u), static_cast<float>(v), 7, 5);
  REQUIRE(p);
  CHECK(p->z() == Approx(z).epsilon(1e-4));
  CHECK(p->x() == Approx(rx * z).margin(1e-7));
  CHECK(p->y() == Approx(ry * z).margin(1e-7));
  CHECK_FALSE(ts::kernels::surface_point(xyz.cview(), cam, -40.0f, 5.0f, 7, 5));
  CHECK_THROWS_AS(ts::kernels::surface_point(xyz.cview(), cam, 3.0f, 3.0f, 8, 5), std::invalid_argument);
}
