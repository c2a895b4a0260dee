#include <catch2/catch.hpp>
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
