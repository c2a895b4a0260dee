#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>
#include <limits>
#include <vector>

#include "ts/control/servoing.hpp"
#include "ts/kernels/geometry/cloud.hpp"

using namespace ts;
using namespace ts::control;

namespace {
const Pose kC_T_B = make_pose(Vec3(0.2, 1.0, -0.4), deg_to_rad(130.0), Vec3(0.02, -0.05, 0.15));
const Pose kE_T_M = make_pose(Vec3(1.0, 0.1, 0.3), deg_to_rad(70.0), Vec3(0.004, 0.012, -0.008));
const Pose kB_T_E = make_pose(Vec3(0.1, -0.3, 1.0), deg_to_rad(40.0), Vec3(0.01, 0.02, -0.12));
// A plate orientation facing the camera, for building marker poses.
Mat3 facing_rotation() { return make_pose(Vec3::UnitX(), deg_to_rad(160.0), Vec3::Zero()).linear(); }
}  // namespace

TEST_CASE("PBVS: the goal of eq. 4 puts the probe face on the desired contact frame", "[control][servoing]") {
  const ProbeGeometry probe = plate_probe_geometry();
  PbvsController pbvs(kE_T_M, probe);
  const Pose C_T_M = kC_T_B * kB_T_E * kE_T_M;
  const Pose C_T_P_now = C_T_M * probe.M_T_P;
  const Waypoint w{Vec3(0.003, -0.002, 0.068), Vec3(0.1, -0.2, 1.0).normalized()};
  const Pose M = make_pose(Vec3(0, 1, 1), deg_to_rad(3.0), Vec3(0.001, 0.002, -0.0015));  // tissue moved
  const Pose P_star = pbvs.desired_contact(w, M, C_T_P_now);
  CHECK((P_star.translation() - M * w.p_C0).norm() < 1e-15);
  CHECK((P_star.linear().col(2) - M.linear() * w.inward_C0).norm() < 1e-12);
  const auto out = pbvs.step(C_T_M, kB_T_E, P_star, kB_T_E, 1e9);  // no rate limit in effect
  // The arm at B_T_E* holds the marker at C_T_M*, whose face is 1 mm into the tissue at P*.
  const Pose face = kC_T_B * out.B_T_E_star * kE_T_M * probe.M_T_P;
  CHECK((face.translation() - (P_star.translation() + 0.001 * P_star.linear().col(2))).norm() < 1e-12);
  CHECK(rotation_angle(face.linear().transpose() * P_star.linear()) < 1e-12);
  CHECK(out.error_mm > 1.0);
  // At the goal, the error of eq. 2 is zero.
  const Pose C_T_M_at_goal = kC_T_B * out.B_T_E_star * kE_T_M;
  const auto again = pbvs.step(C_T_M_at_goal, out.B_T_E_star, P_star, out.B_T_E_star, 0.04);
  CHECK(again.error_mm < 1e-9);
  CHECK(again.error_deg < 1e-9);
  CHECK((again.B_T_E_goal.matrix() - out.B_T_E_star.matrix()).norm() < 1e-12);
}

TEST_CASE("PBVS: the arm pose at the image's capture time, not the newest, gives the right goal",
          "[control][servoing]") {
  const ProbeGeometry probe = plate_probe_geometry();
  PbvsController pbvs(kE_T_M, probe);
  const Pose B_T_E_then = kB_T_E;
  const Pose B_T_E_now = kB_T_E * make_pose(Vec3::UnitX(), deg_to_rad(1.0), Vec3(0.0005, 0, 0));  // moved in 40 ms
  const Pose C_T_M_then = kC_T_B * B_T_E_then * kE_T_M;
  const Pose P_star =
      pbvs.desired_contact({Vec3(0, 0, 0.07), Vec3::UnitZ()}, Pose::Identity(), C_T_M_then * probe.M_T_P);
  const auto right = pbvs.step(C_T_M_then, B_T_E_then, P_star, B_T_E_now, 1e9);
  const auto wrong = pbvs.step(C_T_M_then, B_T_E_now, P_star, B_T_E_now, 1e9);
  const Pose want = kC_T_B.inverse() * right.C_T_M_star * kE_T_M.inverse();
  CHECK(pose_error(right.B_T_E_star, want).translation_m < 1e-12);
  CHECK(pose_error(wrong.B_T_E_star, want).translation_m > 2e-4);
}

TEST_CASE("PBVS: the goal moves at most the rate limits per cycle and converges", "[control][servoing]") {
  const ProbeGeometry probe = plate_probe_geometry();
  PbvsParams limits;
  limits.max_speed_mps = 0.01;
  limits.max_angular_speed_rps = deg_to_rad(30.0);
  PbvsController pbvs(kE_T_M, probe, limits);
  const Pose target_face =
      kC_T_B * kB_T_E * make_pose(Vec3(1, 1, 0), deg_to_rad(20.0), Vec3(0.006, -0.004, 0.003)) * kE_T_M * probe.M_T_P;
  Pose goal = kB_T_E;
  const double dt = 0.04;
  int cycles = 0;
  for (; cycles < 200; ++cycles) {
    const Pose C_T_M = kC_T_B * goal * kE_T_M;  // the arm follows its goal exactly
    const auto out = pbvs.step(C_T_M, goal, target_face * make_pose(Mat3::Identity(), Vec3(0, 0, -0.001)), goal, dt);
    CHECK((out.B_T_E_goal.translation() - goal.translation()).norm() <= 0.01 * dt + 1e-12);
    CHECK(rotation_angle(goal.linear().transpose() * out.B_T_E_goal.linear()) <= deg_to_rad(30.0) * dt + 1e-9);
    goal = out.B_T_E_goal;
    if (!out.limited && out.error_mm < 1e-6) break;
  }
  CHECK(cycles > 5);   // it had to be limited
  CHECK(cycles < 60);  // ~8 mm at 10 mm/s, 20 deg at 30 deg/s: under 1 s
}

TEST_CASE("carried goal: moves on with the tissue between marker images, for a bounded time", "[control][servoing]") {
  const Vec3 v(0.003, -0.001, 0.002);  // m/s
  const std::int64_t t0 = 2'000'000'000;
  // At the goal's time and before it: the goal itself.
  CHECK((carried_goal(kB_T_E, v, t0, t0, 0.1).matrix() - kB_T_E.matrix()).norm() < 1e-15);
  CHECK((carried_goal(kB_T_E, v, t0, t0 - 5'000'000, 0.1).matrix() - kB_T_E.matrix()).norm() < 1e-15);
  // 40 ms later: 40 ms of the velocity on the translation, the rotation held.
  const Pose g = carried_goal(kB_T_E, v, t0, t0 + 40'000'000, 0.1);
  CHECK((g.translation() - (kB_T_E.translation() + 0.04 * v)).norm() < 1e-15);
  CHECK((g.linear() - kB_T_E.linear()).norm() < 1e-15);
  // A goal not renewed stops after max_carry_s.
  const Pose late = carried_goal(kB_T_E, v, t0, t0 + 3'000'000'000, 0.1);
  CHECK((late.translation() - (kB_T_E.translation() + 0.1 * v)).norm() < 1e-15);
  // No velocity: the 25 Hz step of the paper's loop.
  CHECK((carried_goal(kB_T_E, Vec3::Zero(), t0, t0 + 40'000'000, 0.1).matrix() - kB_T_E.matrix()).norm() < 1e-15);
}

TEST_CASE("scan plan: lifted from the reference cloud, resampled every mm, normals inward; off-tissue refused",
          "[control][servoing]") {
  const kernels::RectifiedCamera cam{600.0f, 64.0f, 48.0f, 0.004f, 0.0f};
  Image<float> xyz(128, 96, 3), nrm(128, 96, 3);
  for (int v = 0; v < 96; ++v) {
    for (int u = 0; u < 128; ++u) {
      const double rx = (u - 64.0) / 600.0, ry = (v - 48.0) / 600.0, z = 0.07;  // fronto-parallel at 70 mm
      xyz.at(u, v, 0) = static_cast<float>(rx * z);
      xyz.at(u, v, 1) = static_cast<float>(ry * z);
      xyz.at(u, v, 2) = static_cast<float>(z);
    }
  }
  kernels::normals(xyz.cview(), 2, nrm.view());
  const std::vector<Eigen::Vector2d> line{{30.0, 40.0}, {100.0, 40.0}, {100.0, 70.0}};
  const auto plan = build_scan_plan(line, xyz.cview(), nrm.cview(), cam);
  // 70 px (8.17 mm) then 30 px (3.5 mm) at 0.1167 mm/px: 0, 1..8, the corner, +1..+3, the end.
  REQUIRE(plan.size() == 14);
  for (std::size_t i = 1; i < plan.size(); ++i) {
    const double d = (plan[i].p_C0 - plan[i - 1].p_C0).norm();
    if (i == 9 || i == 13) {
      CHECK(d < 0.001);  // the last piece of a segment
    } else {
      CHECK(d == Approx(0.001).epsilon(1e-6));
    }
  }
  CHECK((plan[9].p_C0 - plan[0].p_C0).norm() == Approx(70.0 / 600.0 * 0.07).epsilon(1e-6));
  for (const auto& w : plan)
    CHECK(w.inward_C0.z() == Approx(1.0).epsilon(1e-9));  // into the surface, away from the camera
  CHECK(plan.front().p_C0.x() == Approx((30.0 - 64.0) / 600.0 * 0.07).margin(1e-9));
  // Sweep at 5 mm/s: after 1 s, 5 mm along the first segment; hold: always the first point.
  CHECK((plan_target(plan, ScanTask::sweep, 1.0, 0.005).p_C0 - plan[5].p_C0).norm() < 1e-9);
  CHECK((plan_target(plan, ScanTask::hold, 3.0, 0.005).p_C0 - plan[0].p_C0).norm() < 1e-12);
  CHECK((plan_target(plan, ScanTask::sweep, 100.0, 0.005).p_C0 - plan.back().p_C0).norm() < 1e-12);
  // A vertex in a hole of the cloud: refused, naming it.
  for (int v = 60; v < 80; ++v)
    for (int u = 90; u < 110; ++u) xyz.at(u, v, 2) = std::numeric_limits<float>::quiet_NaN();
  CHECK_THROWS_WITH(build_scan_plan(line, xyz.cview(), nrm.cview(), cam), Catch::Contains("point 3 (100"));
  const std::vector<Eigen::Vector2d> outside{{-5.0, 10.0}};
  CHECK_THROWS_WITH(build_scan_plan(outside, xyz.cview(), nrm.cview(), cam), Catch::Contains("point 1"));
  // A vertex with depth but off the tissue's segmentation: refused, naming it; on it: accepted.
  Image<std::uint8_t> mask(128, 96, 1);
  for (int v = 0; v < 96; ++v)
    for (int u = 0; u < 128; ++u) mask.at(u, v) = u < 110 && v < 60 ? 255 : 0;
  const std::vector<Eigen::Vector2d> on{{30.0, 40.0}, {100.0, 40.0}}, off{{30.0, 40.0}, {100.0, 40.0}, {40.0, 70.0}};
  CHECK(build_scan_plan(on, xyz.cview(), nrm.cview(), cam, {}, mask.cview()).size() == 10);
  CHECK_THROWS_WITH(build_scan_plan(off, xyz.cview(), nrm.cview(), cam, {}, mask.cview()),
                    Catch::Contains("point 3 (40") && Catch::Contains("not on the tissue"));
  Image<std::uint8_t> small(64, 48, 1);
  CHECK_THROWS_WITH(build_scan_plan(on, xyz.cview(), nrm.cview(), cam, {}, small.cview()),
                    Catch::Contains("differ in size"));
}

TEST_CASE("pivot calibration: the contact point from rocking the probe about it", "[control][servoing]") {
  const Vec3 p_M(0.016, 0.0025, -0.010), p_C(0.004, 0.012, 0.068);
  std::vector<Pose> poses;
  for (int i = 0; i < 12; ++i) {
    const Mat3 R = make_pose(Vec3(std::cos(i), std::sin(i), 0.3), deg_to_rad(5.0 + 2.0 * i), Vec3::Zero()).linear() *
                   facing_rotation();
    poses.push_back(make_pose(R, p_C - R * p_M));
  }
  const auto r = pivot_calibration(poses);
  CHECK((r.p_M - p_M).norm() < 1e-12);
  CHECK((r.p_C - p_C).norm() < 1e-12);
  CHECK(r.rms_mm < 1e-9);
  const auto probe = with_contact_point(plate_probe_geometry(), r.p_M);
  CHECK((probe.M_T_P.translation() - p_M).norm() < 1e-15);
  CHECK_THROWS_WITH(pivot_calibration(std::span(poses).first(3)), Catch::Contains("at least 4"));
  std::vector<Pose> still(6, poses[0]);
  CHECK_THROWS_WITH(pivot_calibration(still), Catch::Contains("rock it"));
}

TEST_CASE("pivot calibration: a hand that slipped is left out; a still probe adds one pose", "[control][servoing]") {
  const Vec3 p_M(0.016, 0.0025, -0.010), p_C(0.004, 0.012, 0.068);
  std::vector<Pose> poses;
  for (int i = 0; i < 20; ++i) {
    const Mat3 R =
        make_pose(Vec3(std::cos(i), std::sin(i), 0.3), deg_to_rad(5.0 + i), Vec3::Zero()).linear() * facing_rotation();
    // Poses 4, 11 and 17: the face slid 3 mm off the fixed point.
    const Vec3 slip = i == 4 || i == 11 || i == 17 ? Vec3(0.003, -0.001, 0.0) : Vec3::Zero();
    poses.push_back(make_pose(R, p_C + slip - R * p_M));
  }
  const auto plain = pivot_calibration(poses);
  std::vector<std::size_t> kept;
  const auto robust = pivot_calibration_robust(poses, &kept);
  CHECK(m_to_mm((plain.p_M - p_M).norm()) > 0.1);  // the slips pull the plain solution off
  CHECK((robust.p_M - p_M).norm() < 1e-9);
  CHECK((robust.p_C - p_C).norm() < 1e-9);
  CHECK(kept.size() == 17);
  CHECK(std::find(kept.begin(), kept.end(), 11) == kept.end());
  // Without slips every pose is kept and the result is the plain one.
  poses[4] = poses[5];
  poses[11] = poses[12];
  poses[17] = poses[18];
  const auto clean = pivot_calibration_robust(poses, &kept);
  CHECK(kept.size() == 20);
  CHECK((clean.p_M - pivot_calibration(poses).p_M).norm() < 1e-15);

  PivotPoseSelector sel(2.0);
  CHECK(sel.offer(poses[0]));
  CHECK_FALSE(sel.offer(poses[0]));  // held still
  const Mat3 R1 = make_pose(Vec3::UnitX(), deg_to_rad(1.5), Vec3::Zero()).linear() * poses[0].linear();
  const Mat3 R3 = make_pose(Vec3::UnitX(), deg_to_rad(3.0), Vec3::Zero()).linear() * poses[0].linear();
  CHECK_FALSE(sel.offer(make_pose(R1, poses[0].translation())));  // 1.5 deg from the first
  CHECK(sel.offer(make_pose(R3, poses[0].translation())));
  CHECK(sel.poses().size() == 2);
  CHECK(sel.spread_deg() == Approx(3.0).margin(1e-9));
}

TEST_CASE("coupling press: as deep as the surface drops below the face along the array", "[control][servoing]") {
  // A cylinder bulging towards the camera, its axis along y: the surface 70 mm away at x = 0 and
  // x^2 / 2R farther at x (R = 80 mm), so a flat 40 mm array along x centred on the top needs
  // 20^2 / 160 = 2.5 mm to touch at its ends; along y (the cylinder's axis) none.
  const kernels::RectifiedCamera cam{300.0f, 200.0f, 150.0f, 0.004f, 0.0f};
  constexpr double kR = 0.080, kZ0 = 0.070;
  Image<float> xyz(400, 300, 3);
  for (int v = 0; v < 300; ++v) {
    for (int u = 0; u < 400; ++u) {
      // The ray (a, b, 1) meets z = z0 + (a z)^2 / 2R: solve for z.
      const double a = (u - 200.0) / 300.0, b = (v - 150.0) / 300.0;
      const double k = a * a / (2.0 * kR);
      const double z = k > 1e-12 ? (1.0 - std::sqrt(1.0 - 4.0 * k * kZ0)) / (2.0 * k) : kZ0;
      xyz.at(u, v, 0) = static_cast<float>(a * z);
      xyz.at(u, v, 1) = static_cast<float>(b * z);
      xyz.at(u, v, 2) = static_cast<float>(z);
    }
  }
  const Waypoint top{Vec3(0.0, 0.0, kZ0), Vec3::UnitZ()};
  const CouplingPress along = coupling_press(top, Vec3::UnitX(), 0.040, 0.001, 0.002, xyz.cview(), cam);
  CHECK(along.samples == 41);
  CHECK(along.drop_m == Approx(0.0025).margin(5e-5));
  CHECK(along.extra_m == Approx(0.0015).margin(5e-5));
  CHECK_FALSE(along.clamped);
  // More than the limit allows: clamped, and said.
  const CouplingPress limited = coupling_press(top, Vec3::UnitX(), 0.040, 0.001, 0.001, xyz.cview(), cam);
  CHECK(limited.clamped);
  CHECK(limited.extra_m == Approx(0.001));
  // Along the cylinder's axis (x given off the face plane: projected onto it) nothing to add.
  const CouplingPress axis = coupling_press(top, Vec3(0.0, 1.0, 0.3), 0.040, 0.001, 0.002, xyz.cview(), cam);
  CHECK(axis.drop_m < 5e-5);
  CHECK(axis.extra_m == 0.0);
  // Only the tissue counts: with the segmentation ending 10 mm either side, the drop there.
  Image<std::uint8_t> mask(400, 300, 1);
  for (int v = 0; v < 300; ++v)
    for (int u = 0; u < 400; ++u) mask.at(u, v) = std::abs(u - 200) <= 40 ? 255 : 0;  // |x| <= 9.3 mm at 70 mm
  const CouplingPress masked = coupling_press(top, Vec3::UnitX(), 0.040, 0.001, 0.002, xyz.cview(), cam, mask.cview());
  CHECK(masked.samples == 19);
  CHECK(masked.drop_m == Approx(0.009 * 0.009 / (2.0 * kR)).margin(5e-5));
  // A waypoint's extra press moves its desired contact frame along the normal; plan_target carries it.
  const PbvsController pbvs(kE_T_M, plate_probe_geometry());
  Waypoint pressed = top;
  pressed.extra_press_m = 0.0015;
  const Pose now = make_pose(Mat3::Identity(), Vec3(0.0, 0.0, 0.06));
  CHECK((pbvs.desired_contact(pressed, Pose::Identity(), now).translation() - Vec3(0.0, 0.0, kZ0 + 0.0015)).norm() <
        1e-12);
  const std::vector<Waypoint> line{top, {Vec3(0.01, 0.0, kZ0), Vec3::UnitZ(), 0.002}};
  CHECK(plan_target(line, ScanTask::sweep, 1.0, 0.005).extra_press_m == Approx(0.001));
  CHECK_THROWS_AS(coupling_press(top, Vec3::UnitX(), 0.0, 0.001, 0.002, xyz.cview(), cam), std::invalid_argument);
}
