#include <catch2/catch.hpp>
#include <cmath>

#include "ts/hal/motion.hpp"
#include "ts/io/errors.hpp"

using namespace ts;
using namespace ts::hal;

TEST_CASE("Respiratory profiles follow Table I", "[hal][motion]") {
  const TissueMotion p1({MotionKind::profile1, Axis::x, 1});
  CHECK(m_to_mm(p1.pose(0.75).translation().x()) == Approx(1.5));  // quarter of the 3 s period
  CHECK(m_to_mm(p1.pose(2.25).translation().x()) == Approx(-1.5));
  CHECK(p1.pose(1.0).translation().y() == 0.0);
  CHECK(m_to_mm(p1.velocity(0.0).x()) == Approx(1.5 * 2 * kPi / 3));
  const TissueMotion p2({MotionKind::profile2, Axis::y, 1});
  CHECK(m_to_mm(p2.pose(1.25).translation().y()) == Approx(1.5));
  const TissueMotion p3({MotionKind::profile3, Axis::z, 1});
  CHECK(m_to_mm(p3.pose(1.25).translation().z()) == Approx(2.5));
  CHECK(m_to_mm(p3.pose(3.75).translation().z()) == Approx(-2.5));
  CHECK(rotation_angle(p3.pose(2.0).linear()) == 0.0);
  CHECK(p1.describe() == "profile1 along x: 1.5 sin(2 pi t / 3 s) mm");
}

TEST_CASE("Free-form motion respects its bounds and starts at rest", "[hal][motion]") {
  for (const std::uint64_t seed : {1u, 2u, 77u}) {
    const TissueMotion m({MotionKind::free_form, Axis::x, seed});
    CHECK(is_valid_pose(m.pose(0.0)));
    CHECK(m.pose(0.0).translation().norm() < 1e-15);
    Vec3 lo = Vec3::Constant(1e9), hi = Vec3::Constant(-1e9);
    double max_speed = 0, max_angle = 0, moved = 0;
    for (int k = 0; k < 60000; ++k) {
      const double t = 0.01 * k;
      const Pose T = m.pose(t);
      lo = lo.cwiseMin(T.translation());
      hi = hi.cwiseMax(T.translation());
      max_speed = std::max(max_speed, m.velocity(t).norm());
      max_angle = std::max(max_angle, rotation_angle(T.linear()));
      moved = std::max(moved, T.translation().norm());
    }
    INFO("seed " << seed);
    CHECK(m_to_mm((hi - lo).maxCoeff()) <= 5.0);
    CHECK(m_to_mm(max_speed) <= 6.0);
    CHECK(rad_to_deg(max_angle) <= 5.0);
    CHECK(m_to_mm(moved) > 1.0);  // it really moves, on all three axes
    CHECK(m_to_mm((hi - lo).minCoeff()) > 0.5);
  }
}

TEST_CASE("The same seed gives the same motion; another seed another", "[hal][motion]") {
  const TissueMotion a({MotionKind::free_form, Axis::x, 5}), b({MotionKind::free_form, Axis::x, 5}),
      c({MotionKind::free_form, Axis::x, 6});
  CHECK(a.pose(12.3).matrix() == b.pose(12.3).matrix());
  CHECK(a.pose(12.3).translation() != c.pose(12.3).translation());
}

TEST_CASE("In-hand rotation stays within 10 degrees without translating", "[hal][motion]") {
  const TissueMotion m({MotionKind::in_hand, Axis::x, 3});
  double max_angle = 0;
  for (int k = 0; k < 15000; ++k) {
    const double t = 0.02 * k;
    max_angle = std::max(max_angle, rotation_angle(m.pose(t).linear()));
    REQUIRE(m.pose(t).translation().norm() == 0.0);
  }
  CHECK(rad_to_deg(max_angle) <= 10.0);
  CHECK(rad_to_deg(max_angle) > 2.0);
  const TissueMotion s({MotionKind::still, Axis::x, 3});
  CHECK(s.pose(17.0).matrix() == Pose::Identity().matrix());
}

TEST_CASE("Motion names parse, and bad names say what is accepted", "[hal][motion]") {
  CHECK(parse_motion_kind("free-form") == MotionKind::free_form);
  CHECK(parse_axis("z") == Axis::z);
  CHECK(to_string(parse_motion_kind("static")) == "static");
  CHECK_THROWS_WITH(parse_motion_kind("sine"), Catch::Contains("use static, profile1"));
  CHECK_THROWS_AS(parse_axis("w"), io::InputError);
}

TEST_CASE("A profile along xyz: the profile's period on all three axes, amplitude shared, seeded", "[hal][motion]") {
  const TissueMotion m({MotionKind::profile1, Axis::xyz, 4});
  const TissueMotion same({MotionKind::profile1, Axis::xyz, 4}), other({MotionKind::profile1, Axis::xyz, 5});
  CHECK(m.pose(0.0).translation().norm() < 1e-15);
  double peak = 0.0;
  int axes_moving = 0;
  std::array<double, 3> range{};
  for (int k = 0; k <= 3000; ++k) {
    const double t = 0.001 * k;
    const Vec3 p = m.pose(t).translation();
    peak = std::max(peak, p.norm());
    for (int i = 0; i < 3; ++i)
      range[static_cast<std::size_t>(i)] = std::max(range[static_cast<std::size_t>(i)], std::abs(p[i]));
    // Periodic with the profile's 3 s.
    CHECK((m.pose(t + 3.0).translation() - p).norm() < 1e-12);
    CHECK((same.pose(t).translation() - p).norm() == 0.0);
  }
  for (const double r : range) axes_moving += r > 1e-4 ? 1 : 0;
  CHECK(axes_moving >= 2);
  // Each axis at most the profile's 3 mm peak to peak (its share of 1.5 mm amplitude, twice).
  for (const double r : range) CHECK(r <= 2 * 1.5e-3 + 1e-12);
  CHECK((other.pose(1.0).translation() - m.pose(1.0).translation()).norm() > 1e-5);
  CHECK(m.pose(1.0).linear().isApprox(Mat3::Identity()));
  CHECK_THAT(m.describe(), Catch::Contains("along x, y and z"));
  CHECK(parse_axis("xyz") == Axis::xyz);
}
