#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>
#include <opencv2/calib3d.hpp>
#include <random>
#include <vector>

#include "ts/control/hand_eye.hpp"

using namespace ts;
using namespace ts::control;

namespace {

struct Truth {
  Pose C_T_B, E_T_M;
};

// EE poses rotating up to `max_deg` about random axes around a point ~100 mm in front of the
// camera (tracking_anchor.md section 5's set-up), with PnP and kinematic noise.
std::vector<HandEyeSample> samples(const Truth& g, int n, std::mt19937& rng, double max_deg, double pnp_deg,
                                   double pnp_mm, double kin_deg, double kin_mm) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::normal_distribution<double> N(0.0, 1.0);
  auto jitter = [&](double deg, double mm) {
    return make_pose(Vec3(N(rng), N(rng), N(rng)), deg_to_rad(deg) * std::abs(N(rng)),
                     mm_to_m(mm) * Vec3(N(rng), N(rng), N(rng)));
  };
  const Pose B_T_E0 = g.C_T_B.inverse() * make_pose(Mat3::Identity(), Vec3(0, 0, 0.1)) * g.E_T_M.inverse();
  std::vector<HandEyeSample> out;
  for (int i = 0; i < n; ++i) {
    const Pose move = make_pose(Vec3(u(rng), u(rng), u(rng)), deg_to_rad(max_deg) * u(rng),
                                Vec3(0.025 * u(rng), 0.025 * u(rng), 0.025 * u(rng)));
    const Pose B_T_E = B_T_E0 * move;
    const Pose C_T_M = g.C_T_B * B_T_E * g.E_T_M;
    out.push_back({B_T_E * jitter(kin_deg, kin_mm), C_T_M * jitter(pnp_deg, pnp_mm)});
  }
  return out;
}

Truth truth() {
  return {make_pose(Vec3(0.2, 1.0, -0.4), deg_to_rad(130.0), Vec3(0.02, -0.05, 0.15)),
          make_pose(Vec3(1.0, 0.1, 0.3), deg_to_rad(70.0), Vec3(0.004, 0.012, -0.008))};
}

}  // namespace

TEST_CASE("hand-eye (Shah): exact on noise-free poses and equal to OpenCV's SHAH", "[control][hand_eye]") {
  std::mt19937 rng(5);
  const Truth g = truth();
  const auto s = samples(g, 15, rng, 45.0, 0, 0, 0, 0);
  const auto r = solve_hand_eye_shah(s);
  CHECK(pose_error(r.C_T_B, g.C_T_B).translation_m < 1e-9);
  CHECK(pose_error(r.C_T_B, g.C_T_B).rotation_rad < 1e-9);
  CHECK(pose_error(r.E_T_M, g.E_T_M).translation_m < 1e-9);
  CHECK(r.rms_translation_mm < 1e-6);
  // OpenCV: A X = Z B with A = world2cam (marker in camera), B = base2gripper (EE in base).
  std::vector<cv::Mat> Rw, tw, Rb, tb;
  for (const auto& p : s) {
    cv::Mat R1(3, 3, CV_64F), t1(3, 1, CV_64F), R2(3, 3, CV_64F), t2(3, 1, CV_64F);
    for (int a = 0; a < 3; ++a) {
      for (int b = 0; b < 3; ++b) {
        R1.at<double>(a, b) = p.C_T_M.linear()(a, b);
        R2.at<double>(a, b) = p.B_T_E.linear()(a, b);
      }
      t1.at<double>(a) = p.C_T_M.translation()(a);
      t2.at<double>(a) = p.B_T_E.translation()(a);
    }
    Rw.push_back(R1), tw.push_back(t1), Rb.push_back(R2), tb.push_back(t2);
  }
  cv::Mat R_b2w, t_b2w, R_g2c, t_g2c;
  cv::calibrateRobotWorldHandEye(Rw, tw, Rb, tb, R_b2w, t_b2w, R_g2c, t_g2c, cv::CALIB_ROBOT_WORLD_HAND_EYE_SHAH);
  Mat3 R;
  Vec3 t;
  for (int a = 0; a < 3; ++a) {
    for (int b = 0; b < 3; ++b) R(a, b) = R_g2c.at<double>(a, b);
    t(a) = t_g2c.at<double>(a);
  }
  CHECK(pose_error(r.C_T_B, make_pose(R, t)).translation_m < 1e-7);
  CHECK(pose_error(r.C_T_B, make_pose(R, t)).rotation_rad < 1e-7);
}

TEST_CASE("hand-eye (Shah): with the anchor's noise, 15 poses, as accurate as OpenCV's", "[control][hand_eye]") {
  std::vector<double> ours_r, ours_t;
  for (int seed = 0; seed < 30; ++seed) {
    std::mt19937 rng(static_cast<unsigned>(100 + seed));
    const Truth g = truth();
    const auto r = solve_hand_eye_shah(samples(g, 15, rng, 45.0, 0.2, 0.3, 0.1, 0.5));
    ours_r.push_back(rad_to_deg(pose_error(r.C_T_B, g.C_T_B).rotation_rad));
    ours_t.push_back(m_to_mm(pose_error(r.C_T_B, g.C_T_B).translation_m));
  }
  std::nth_element(ours_r.begin(), ours_r.begin() + 15, ours_r.end());
  std::nth_element(ours_t.begin(), ours_t.begin() + 15, ours_t.end());
  INFO("median C_T_B error " << ours_r[15] << " deg, " << ours_t[15] << " mm");
  // tracking_anchor.md: OpenCV's SHAH 0.27 deg / 0.90 mm median in this set-up.
  CHECK(ours_r[15] < 0.4);
  CHECK(ours_t[15] < 1.3);
}

TEST_CASE("hand-eye: too few poses and degenerate pose sets are refused with a reason", "[control][hand_eye]") {
  std::mt19937 rng(9);
  const Truth g = truth();
  auto s = samples(g, 15, rng, 45.0, 0, 0, 0, 0);
  CHECK_THROWS_WITH(solve_hand_eye_shah(std::span(s).first(2)), Catch::Contains("at least 3"));
  // Pure translations.
  std::vector<HandEyeSample> trans;
  for (int i = 0; i < 10; ++i) {
    const Pose B_T_E = make_pose(Mat3::Identity(), Vec3(0.01 * i, 0.003 * i * i, -0.002 * i));
    trans.push_back({B_T_E, g.C_T_B * B_T_E * g.E_T_M});
  }
  CHECK_THROWS_WITH(solve_hand_eye_shah(trans), Catch::Contains("pure translation"));
  // Rotations about one axis only.
  std::vector<HandEyeSample> one_axis;
  for (int i = 0; i < 10; ++i) {
    const Pose B_T_E = make_pose(Vec3::UnitZ(), deg_to_rad(8.0 * i), Vec3(0.01 * i, 0, 0));
    one_axis.push_back({B_T_E, g.C_T_B * B_T_E * g.E_T_M});
  }
  CHECK_THROWS_WITH(solve_hand_eye_shah(one_axis), Catch::Contains("two different axes"));
  s[3].C_T_M.translation().x() = std::numeric_limits<double>::quiet_NaN();
  CHECK_THROWS_WITH(solve_hand_eye_shah(s), Catch::Contains("pose 3 is not finite"));
}

namespace {

// A PSM whose real kinematics differ from the nominal by `truth_c`, observed through the marker at
// the hand-eye collection's joint targets, with PnP noise.
struct KinematicBench {
  PsmKinematics nominal;
  KinematicCorrections truth_c;
  Truth g;
  std::vector<KinematicSample> samples;
  std::vector<HandEyeSample> nominal_samples;
};

KinematicBench kinematic_bench(const KinematicCorrections& c, std::uint64_t seed, double pnp_deg, double pnp_mm) {
  KinematicBench b;
  b.truth_c = c;
  const PsmKinematics real = b.nominal.corrected(c);
  const JointVector centre{0.0, 0.0, 0.12, 0.0, 0.0, 0.0};
  HandEyeCollectionParams p;
  p.seed = seed;
  p.max_targets = 15;
  const auto targets = hand_eye_targets(centre, b.nominal, p);
  // The base 70 mm behind and beside the camera's view, the marker 30 mm from the tip.
  b.g.E_T_M = make_pose(Vec3(1.0, 0.2, 0.3), deg_to_rad(60.0), Vec3(0.01, 0.02, -0.03));
  b.g.C_T_B = make_pose(Vec3(0.3, 1.0, 0.2), deg_to_rad(120.0), Vec3::Zero());
  b.g.C_T_B.translation() = Vec3(0.0, 0.0, 0.07) - (b.g.C_T_B * real.forward(centre) * b.g.E_T_M).translation();
  std::mt19937 rng(static_cast<std::mt19937::result_type>(seed));
  std::normal_distribution<double> N(0.0, 1.0);
  for (const auto& q : targets) {
    const Pose jitter = make_pose(Vec3(N(rng), N(rng), N(rng)), deg_to_rad(pnp_deg) * std::abs(N(rng)),
                                  mm_to_m(pnp_mm) * Vec3(N(rng), N(rng), N(rng)));
    const Pose C_T_M = b.g.C_T_B * real.forward(q) * b.g.E_T_M * jitter;
    b.samples.push_back({q, C_T_M});
    b.nominal_samples.push_back({b.nominal.forward(q), C_T_M});
  }
  return b;
}

KinematicCorrections some_offsets(bool with_gauges) {
  KinematicCorrections c;
  c.joint_offset = {with_gauges ? deg_to_rad(0.4) : 0.0, deg_to_rad(-0.35), 0.8e-3, deg_to_rad(0.45), deg_to_rad(-0.3),
                    with_gauges ? deg_to_rad(0.25) : 0.0};
  c.shaft_length_m = with_gauges ? 0.2e-3 : 0.0;
  c.wrist_link_m = 0.1e-3;
  return c;
}

}  // namespace

TEST_CASE("kinematic calibration: recovers the identifiable joint offsets exactly from noise-free poses",
          "[control][hand_eye]") {
  const auto b = kinematic_bench(some_offsets(false), 3, 0.0, 0.0);
  const auto shah = solve_hand_eye_shah(b.nominal_samples);
  // Shah alone leaves the offsets in C_T_B and E_T_M: residuals well above zero.
  CHECK(shah.rms_rotation_deg > 0.05);
  KinematicCalibrationParams wide;  // priors so wide that they do not pull the estimate
  wide.joint_offset_prior_deg = 1e4;
  wide.insertion_prior_mm = 1e4;
  wide.wrist_link_prior_mm = 1e4;
  const auto k = refine_kinematics(b.samples, b.nominal, shah, wide);
  for (std::size_t i = 1; i < 5; ++i) CHECK(std::abs(k.corrections.joint_offset[i] - b.truth_c.joint_offset[i]) < 1e-7);
  CHECK(std::abs(k.corrections.wrist_link_m - b.truth_c.wrist_link_m) < 1e-7);
  CHECK(k.corrections.joint_offset[0] == 0.0);
  CHECK(k.corrections.joint_offset[5] == 0.0);
  CHECK(k.corrections.shaft_length_m == 0.0);
  CHECK(pose_error(k.hand_eye.C_T_B, b.g.C_T_B).rotation_rad < 1e-7);
  CHECK(pose_error(k.hand_eye.C_T_B, b.g.C_T_B).translation_m < 1e-7);
  CHECK(pose_error(k.hand_eye.E_T_M, b.g.E_T_M).rotation_rad < 1e-7);
  CHECK(k.hand_eye.rms_rotation_deg < 1e-5);
  CHECK(k.hand_eye.rms_translation_mm < 1e-5);
  CHECK(k.sigma.joint_offset[1] > 0.0);
  CHECK(k.sigma.joint_offset[0] == 0.0);
}

TEST_CASE(
    "kinematic calibration: the outer yaw and wrist yaw offsets go into C_T_B and E_T_M, the shaft into "
    "the insertion",
    "[control][hand_eye]") {
  const KinematicCorrections c = some_offsets(true);
  const auto b = kinematic_bench(c, 4, 0.0, 0.0);
  KinematicCalibrationParams wide;
  wide.joint_offset_prior_deg = 1e4;
  wide.insertion_prior_mm = 1e4;
  wide.wrist_link_prior_mm = 1e4;
  const auto k = refine_kinematics(b.samples, b.nominal, solve_hand_eye_shah(b.nominal_samples), wide);
  // Every pose is explained exactly ...
  CHECK(k.hand_eye.rms_rotation_deg < 1e-5);
  CHECK(k.hand_eye.rms_translation_mm < 1e-5);
  // ... with the insertion carrying the shaft and the poses the gauges.
  CHECK(std::abs(k.corrections.joint_offset[2] - (c.joint_offset[2] + c.shaft_length_m)) < 1e-7);
  CHECK(std::abs(k.corrections.joint_offset[3] - c.joint_offset[3]) < 1e-7);
  CHECK(std::abs(pose_error(k.hand_eye.C_T_B, b.g.C_T_B).rotation_rad - c.joint_offset[0]) < 1e-7);
  CHECK(std::abs(pose_error(k.hand_eye.E_T_M, b.g.E_T_M).rotation_rad - c.joint_offset[5]) < 1e-7);
}

TEST_CASE("kinematic calibration: with marker noise it beats Shah alone on C_T_B", "[control][hand_eye]") {
  std::vector<double> shah_deg, refined_deg, refined_mm, offset_err_deg;
  for (std::uint64_t seed = 1; seed <= 9; ++seed) {
    const auto b = kinematic_bench(some_offsets(false), seed, 0.1, 0.2);
    const auto shah = solve_hand_eye_shah(b.nominal_samples);
    const auto k = refine_kinematics(b.samples, b.nominal, shah);
    shah_deg.push_back(rad_to_deg(pose_error(shah.C_T_B, b.g.C_T_B).rotation_rad));
    refined_deg.push_back(rad_to_deg(pose_error(k.hand_eye.C_T_B, b.g.C_T_B).rotation_rad));
    refined_mm.push_back(m_to_mm(pose_error(k.hand_eye.C_T_B, b.g.C_T_B).translation_m));
    for (std::size_t i = 1; i < 5; i += 2) {
      offset_err_deg.push_back(rad_to_deg(std::abs(k.corrections.joint_offset[i] - b.truth_c.joint_offset[i])));
    }
  }
  auto med = [](std::vector<double> v) {
    std::sort(v.begin(), v.end());
    return v[v.size() / 2];
  };
  INFO("Shah " << med(shah_deg) << " deg, refined " << med(refined_deg) << " deg / " << med(refined_mm)
               << " mm, offset error " << med(offset_err_deg) << " deg");
  CHECK(med(refined_deg) < 0.5 * med(shah_deg));
  CHECK(med(refined_deg) < 0.25);
  CHECK(med(refined_mm) < 1.0);
  CHECK(med(offset_err_deg) < 0.2);
}

TEST_CASE("kinematic calibration: too few, non-finite and degenerate pose sets are refused", "[control][hand_eye]") {
  const auto b = kinematic_bench(some_offsets(false), 2, 0.0, 0.0);
  const auto shah = solve_hand_eye_shah(b.nominal_samples);
  const std::vector<KinematicSample> five(b.samples.begin(), b.samples.begin() + 5);
  CHECK_THROWS_WITH(refine_kinematics(five, b.nominal, shah), Catch::Contains("at least 6"));
  auto bad = b.samples;
  bad[3].q[4] = std::nan("");
  CHECK_THROWS_WITH(refine_kinematics(bad, b.nominal, shah), Catch::Contains("pose 3 is not finite"));
  std::vector<KinematicSample> still(8, b.samples[0]);
  for (std::size_t i = 0; i < still.size(); ++i) still[i].q[2] += 1e-3 * static_cast<double>(i);
  CHECK_THROWS_WITH(refine_kinematics(still, b.nominal, shah), Catch::Contains("pure translation"));
}

TEST_CASE("hand-eye (Shah, robust): a wrong marker pose is left out, good poses are all kept", "[control][hand_eye]") {
  std::mt19937 rng(9);
  const Truth g = truth();
  auto s = samples(g, 15, rng, 45.0, 0.1, 0.2, 0.05, 0.2);
  std::vector<std::size_t> kept;
  const auto clean = solve_hand_eye_shah_robust(s, kept);
  CHECK(kept.size() == s.size());
  CHECK(pose_error(clean.C_T_B, g.C_T_B).rotation_rad < deg_to_rad(0.3));
  // The tracker flips one pose (a mirrored plate, 20 degrees off).
  s[6].C_T_M = s[6].C_T_M * make_pose(Vec3(1.0, 0.0, 0.0), deg_to_rad(20.0), Vec3(0.0, 0.004, 0.0));
  const auto plain = solve_hand_eye_shah(s);
  const auto robust = solve_hand_eye_shah_robust(s, kept);
  CHECK(pose_error(plain.C_T_B, g.C_T_B).rotation_rad > deg_to_rad(0.5));
  CHECK(pose_error(robust.C_T_B, g.C_T_B).rotation_rad < deg_to_rad(0.3));
  REQUIRE(kept.size() == s.size() - 1);
  CHECK(std::find(kept.begin(), kept.end(), std::size_t{6}) == kept.end());
  CHECK(robust.poses == static_cast<int>(s.size()) - 1);
}
