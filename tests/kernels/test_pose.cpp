#include <catch2/catch.hpp>
#include <cmath>
#include <limits>

#include "ts/core/pose.hpp"

using namespace ts;

TEST_CASE("T_a_b composes and maps b-coordinates into a", "[core][pose]") {
  const Pose T_b_c = make_pose(Vec3::UnitZ(), kPi / 2, Vec3(0.1, 0.0, 0.0));
  const Pose T_a_b = make_pose(Vec3::UnitX(), 0.0, Vec3(0.0, 0.0, 0.5));
  const Vec3 p_c(1.0, 0.0, 0.0);
  const Vec3 p_a = (T_a_b * T_b_c) * p_c;
  CHECK(p_a.x() == Approx(0.1).margin(1e-12));
  CHECK(p_a.y() == Approx(1.0).margin(1e-12));
  CHECK(p_a.z() == Approx(0.5).margin(1e-12));
}

TEST_CASE("rotation_angle is accurate near 0 and near pi", "[core][pose]") {
  for (const double a : {0.0, 1e-9, 1e-4, 0.3, 1.0, 2.5, kPi - 1e-6, kPi}) {
    const Mat3 R = Eigen::AngleAxisd(a, Vec3(1, 2, 3).normalized()).toRotationMatrix();
    CHECK(rotation_angle(R) == Approx(a).margin(1e-9));
  }
}

TEST_CASE("pose_error reports translation and relative rotation", "[core][pose]") {
  const Pose A = make_pose(Vec3::UnitY(), deg_to_rad(10.0), Vec3(0.01, 0.02, 0.03));
  const Pose B = A * make_pose(Vec3::UnitX(), deg_to_rad(1.3), Vec3::Zero());
  Pose C = B;
  C.translation() += Vec3(0.0, mm_to_m(0.7), 0.0);
  const auto e = pose_error(A, C);
  CHECK(m_to_mm(e.translation_m) == Approx(0.7).epsilon(1e-9));
  CHECK(rad_to_deg(e.rotation_rad) == Approx(1.3).epsilon(1e-9));
  const auto r = pose_error(C, A);
  CHECK(r.translation_m == Approx(e.translation_m));
  CHECK(r.rotation_rad == Approx(e.rotation_rad));
}

TEST_CASE("is_valid_pose rejects non-finite and non-rotation matrices", "[core][pose]") {
  Pose T = make_pose(Vec3::UnitZ(), 0.4, Vec3(1, 2, 3));
  CHECK(is_valid_pose(T));
  Pose nan = T;
  nan.translation().x() = std::numeric_limits<double>::quiet_NaN();
  CHECK_FALSE(is_valid_pose(nan));
  Pose scaled = T;
  scaled.linear() *= 1.01;
  CHECK_FALSE(is_valid_pose(scaled));
  Pose mirrored = T;
  mirrored.linear().col(2) *= -1.0;
  CHECK_FALSE(is_valid_pose(mirrored));
}

TEST_CASE("nearest_rotation repairs a perturbed rotation", "[core][pose]") {
  const Mat3 R = Eigen::AngleAxisd(0.7, Vec3(0, 1, 1).normalized()).toRotationMatrix();
  Mat3 M = R;
  M(0, 1) += 1e-3;
  M(2, 2) -= 2e-3;
  const Mat3 Q = nearest_rotation(M);
  CHECK((Q.transpose() * Q - Mat3::Identity()).norm() < 1e-12);
  CHECK(Q.determinant() == Approx(1.0));
  CHECK(rotation_angle(Q.transpose() * R) < 2e-3);
  // A reflection comes back as the closest proper rotation.
  Mat3 F = Mat3::Identity();
  F(2, 2) = -1.0;
  CHECK(nearest_rotation(F).determinant() == Approx(1.0));
}
