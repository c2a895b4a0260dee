#include <catch2/catch.hpp>
#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include "ts/kernels/geometry/rigid.hpp"

using namespace ts;
using namespace ts::kernels;

namespace {
std::vector<Vec3> surface_points(std::size_t n, std::mt19937& rng) {
  std::uniform_real_distribution<double> u(-0.03, 0.03);
  std::vector<Vec3> p;
  for (std::size_t i = 0; i < n; ++i) {
    const double x = u(rng), y = u(rng);
    p.emplace_back(x, y, 0.07 + 0.004 * std::cos(40 * x) * std::cos(40 * y));  // a dome 70 mm away
  }
  return p;
}
}  // namespace

TEST_CASE("kabsch: exact on noise-free data, proper rotations only", "[kernels][geometry]") {
  std::mt19937 rng(3);
  const auto src = surface_points(20, rng);
  const Pose T = make_pose(Vec3(0.3, -1.0, 0.2), deg_to_rad(4.0), Vec3(0.002, -0.003, 0.001));
  std::vector<Vec3> dst;
  for (const auto& p : src) dst.push_back(T * p);
  const auto fit = kabsch(src, dst);
  REQUIRE(fit);
  const auto e = pose_error(*fit, T);
  CHECK(e.translation_m < 1e-12);
  CHECK(e.rotation_rad < 1e-12);
  CHECK(fit->linear().determinant() == Approx(1.0));
  // A mirrored point set has no proper rotation onto it: the fix keeps det = +1.
  std::vector<Vec3> mirrored;
  for (const auto& p : src) mirrored.emplace_back(-p.x(), p.y(), p.z());
  const auto m = kabsch(src, mirrored);
  REQUIRE(m);
  CHECK(m->linear().determinant() == Approx(1.0));
  // Degenerate inputs.
  const std::vector<Vec3> line{{0, 0, 0}, {1, 0, 0}, {2, 0, 0}, {3, 0, 0}};
  CHECK_FALSE(kabsch(line, line));
  CHECK_FALSE(kabsch(std::span(src).first(2), std::span(dst).first(2)));
  std::vector<Vec3> bad = dst;
  bad[1].x() = std::numeric_limits<double>::quiet_NaN();
  CHECK_FALSE(kabsch(src, bad));
  CHECK_THROWS_AS(kabsch(src, std::span(dst).first(3)), std::invalid_argument);
}

TEST_CASE("ransac_rigid: recovers the motion with 30 % gross outliers, deterministic for a seed",
          "[kernels][geometry]") {
  std::mt19937 rng(11);
  const auto src = surface_points(30, rng);
  const Pose T = make_pose(Vec3(1.0, 0.5, -0.3), deg_to_rad(3.0), Vec3(-0.004, 0.002, 0.003));
  std::normal_distribution<double> noise(0.0, 1e-4);
  std::uniform_real_distribution<double> gross(-0.01, 0.01);
  std::vector<Vec3> dst;
  std::vector<bool> outlier;
  for (std::size_t i = 0; i < src.size(); ++i) {
    const bool out = i % 10 < 3;
    Vec3 d = T * src[i] + Vec3(noise(rng), noise(rng), noise(rng));
    if (out) d += Vec3(gross(rng), gross(rng), 0.01);
    dst.push_back(d);
    outlier.push_back(out);
  }
  const double nan = std::numeric_limits<double>::quiet_NaN();
  dst.at(5) = Vec3(nan, nan, nan);
  RansacRigidParams p;
  std::vector<std::uint8_t> mask(src.size());
  const auto r = ransac_rigid(src, dst, p, mask);
  REQUIRE(r.ok);
  // The answer is the least-squares fit on exactly the true inliers, close to the truth given the
  // 0.1 mm noise on points ~70 mm from the camera.
  std::vector<std::uint8_t> truth(src.size());
  for (std::size_t i = 0; i < src.size(); ++i) truth[i] = !outlier[i] && i != 5 ? 1 : 0;
  const auto lsq = kabsch(src, dst, truth);
  REQUIRE(lsq);
  CHECK(pose_error(r.T, *lsq).translation_m < 1e-12);
  const auto e = pose_error(r.T, T);
  CHECK(e.translation_m < 3e-4);
  CHECK(e.rotation_rad < deg_to_rad(0.3));
  for (std::size_t i = 0; i < src.size(); ++i) {
    INFO("point " << i);
    if (i == 5) {
      CHECK(mask[i] == 0);
    } else {
      CHECK(mask[i] == (outlier[i] ? 0 : 1));
    }
  }
  CHECK(r.inliers == 20);
  CHECK(r.rms_m < 3e-4);
  const auto again = ransac_rigid(src, dst, p);
  CHECK(again.T.matrix() == r.T.matrix());
  // Too few usable correspondences: no model, never a non-finite pose.
  const auto few = ransac_rigid(std::span(src).first(2), std::span(dst).first(2), p);
  CHECK_FALSE(few.ok);
  CHECK(few.T.matrix().allFinite());
}
