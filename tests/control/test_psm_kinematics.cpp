// Classic PSM kinematics: the digest's reference poses, the Jacobian against finite differences,
// inverse kinematics round trips over the workspace, the RCM rules and joint limits, the coupling.
#include <catch2/catch.hpp>

#include <random>

#include "ts/control/psm_kinematics.hpp"
#include "ts/io/dvrk_tool.hpp"

using namespace ts;
using control::JointVector;

TEST_CASE("Forward kinematics matches the digest's reference poses", "[control][kinematics]") {
  const control::PsmKinematics k;
  CHECK(k.tool().name == "CADIERE_FORCEPS_400049");
  const Pose zero = k.forward({0, 0, 0, 0, 0, 0});
  CHECK(zero.translation().x() == Approx(0.0).margin(1e-12));
  CHECK(zero.translation().y() == Approx(0.0).margin(1e-12));
  CHECK(zero.translation().z() == Approx(0.0065).margin(1e-12));
  Mat3 R;
  R << 0, 1, 0, 1, 0, 0, 0, 0, -1;
  CHECK((zero.linear() - R).norm() < 1e-12);
  CHECK(k.forward({0, 0, 0.12, 0, 0, 0}).translation().z() == Approx(-0.1135).margin(1e-12));
  // Outer yaw and pitch pivot the shaft about the RCM: the tip stays on a sphere.
  const double r = k.forward({0, 0, 0.15, 0, 0, 0}).translation().norm();
  CHECK(k.forward({0.4, -0.3, 0.15, 0, 0, 0}).translation().norm() == Approx(r).epsilon(1e-12));
}

TEST_CASE("The Jacobian is the derivative of forward kinematics", "[control][kinematics]") {
  const control::PsmKinematics k;
  const JointVector q{0.3, -0.2, 0.14, 0.5, -0.4, 0.25};
  const auto J = k.jacobian(q);
  const Pose f0 = k.forward(q);
  for (int i = 0; i < 6; ++i) {
    JointVector qp = q;
    const double h = 1e-7;
    qp[static_cast<std::size_t>(i)] += h;
    const Pose f1 = k.forward(qp);
    const Vec3 dv = (f1.translation() - f0.translation()) / h;
    const Eigen::AngleAxisd aa(f1.linear() * f0.linear().transpose());
    const Vec3 dw = aa.angle() * aa.axis() / h;
    CHECK((dv - J.block<3, 1>(0, i)).norm() < 1e-5);
    CHECK((dw - J.block<3, 1>(3, i)).norm() < 1e-5);
  }
}

TEST_CASE("Inverse kinematics round-trips over the workspace", "[control][kinematics]") {
  const control::PsmKinematics k;
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> u(-1.0, 1.0), ins(0.07, 0.23);
  int solved = 0;
  for (int trial = 0; trial < 200; ++trial) {
    const JointVector q{0.9 * 1.588 * u(rng), 0.9 * 0.925 * u(rng), ins(rng),
                        0.9 * 4.538 * u(rng), 0.9 * 1.396 * u(rng), 0.9 * 1.396 * u(rng)};
    const Pose goal = k.forward(q);
    // Seeded from a nearby configuration, as the servo loop does.
    JointVector seed = q;
    for (double& v : seed) {
      v += 0.05 * u(rng);
    }
    JointVector out{};
    const Status s = k.inverse(goal, seed, out);
    INFO("trial " << trial << ": " << s.reason());
    REQUIRE(s.is_ok());
    const Pose back = k.forward(out);
    CHECK((back.translation() - goal.translation()).norm() < 1e-9);
    CHECK(Eigen::AngleAxisd(back.linear() * goal.linear().transpose()).angle() < 1e-9);
    ++solved;
  }
  CHECK(solved == 200);
  // From a far seed (the zero pose with some insertion) too.
  const JointVector q{0.5, 0.3, 0.15, 1.0, 0.4, -0.3};
  JointVector out{};
  REQUIRE(k.inverse(k.forward(q), {0, 0, 0.1, 0, 0, 0}, out).is_ok());
  CHECK((k.forward(out).translation() - k.forward(q).translation()).norm() < 1e-9);
}

TEST_CASE("Inverse kinematics refuses goals that break the RCM rules or the limits", "[control][kinematics]") {
  const control::PsmKinematics k;
  JointVector out{};
  Pose at_rcm = k.forward({0, 0, 0.0065, 0, 0, 0});
  Status s = k.inverse(at_rcm, {0, 0, 0.1, 0, 0, 0}, out);
  CHECK_THAT(std::string(s.reason()), Catch::Contains("from the remote centre of motion"));
  // A shallow goal: the shaft's end would not be inside the body far enough.
  s = k.inverse(k.forward({0, 0, 0.05, 0, 0, 0}), {0, 0, 0.05, 0, 0, 0}, out);
  CHECK_THAT(std::string(s.reason()), Catch::Contains("inside the remote centre of motion"));
  // Deeper than the insertion stage reaches.
  s = k.inverse(k.forward({0, 0, 0.30, 0, 0, 0}), {0, 0, 0.2, 0, 0, 0}, out);
  CHECK(s.code() == StatusCode::error);
  CHECK(k.check_limits({0, 1.2, 0.1, 0, 0, 0}).code() == StatusCode::error);
  CHECK_THAT(std::string(k.check_limits({0, 1.2, 0.1, 0, 0, 0}).reason()), Catch::Contains("outer pitch"));
  Pose nan_goal = Pose::Identity();
  nan_goal.translation().x() = std::nan("");
  CHECK(k.inverse(nan_goal, {0, 0, 0.1, 0, 0, 0}, out).code() == StatusCode::error);
}

TEST_CASE("The tool coupling maps actuators to joints and back", "[control][kinematics]") {
  const control::PsmKinematics k(control::large_needle_driver_400006());
  const std::array<double, 7> a{0.1, -0.2, 0.12, 0.3, -0.4, 0.5, 0.2};
  const auto j = k.actuator_to_joint(a);
  CHECK(j[0] == a[0]);
  CHECK(j[2] == a[2]);
  CHECK(j[3] == Approx(-1.5632 * 0.3));
  CHECK(j[5] == Approx(-0.8306 * -0.4 + 0.6089 * 0.5 + 0.6089 * 0.2));
  const auto back = k.joint_to_actuator(j);
  for (std::size_t i = 0; i < 7; ++i) {
    CHECK(back[i] == Approx(a[i]).margin(1e-12));
  }
}

TEST_CASE("A dVRK arm kinematics file written from the digest reproduces the built-in kinematics",
          "[control][kinematics][dvrk_io]") {
  const auto file = ts::io::read_dvrk_psm_kinematics(std::string(TS_TEST_DATA_DIR) + "/dvrk/PSM-classic.json");
  const ts::control::PsmKinematics from_file(file.rows, ts::control::cadiere_forceps_400049());
  const ts::control::PsmKinematics built_in;
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-0.8, 0.8), ins(0.05, 0.2);
  for (int k = 0; k < 50; ++k) {
    const ts::control::JointVector q{u(rng), u(rng), ins(rng), u(rng), u(rng), u(rng)};
    const ts::Pose a = from_file.forward(q), b = built_in.forward(q);
    CHECK((a.matrix() - b.matrix()).cwiseAbs().maxCoeff() < 1e-12);
  }
  for (std::size_t i = 0; i < 3; ++i) {
    CHECK(from_file.rows()[i].q_min == built_in.rows()[i].q_min);
    CHECK(from_file.rows()[i].q_max == built_in.rows()[i].q_max);
    CHECK(from_file.rows()[i].prismatic == built_in.rows()[i].prismatic);
  }
}
