#include "sim_arm.hpp"

#include <opencv2/imgproc.hpp>
#include <optional>
#include <string>
#include <vector>

#include "ts/control/marker_tracker.hpp"
#include "ts/core/splitmix.hpp"
#include "ts/io/dvrk_tool.hpp"
#include "ts/io/errors.hpp"
#include "ts/io/probe_file.hpp"

namespace ts::app {

Pose marker_T_tip(const hal::mock::ProbeModel& probe) {
  const Vec3 z = -probe.shaft_direction_M.normalized();
  const Vec3 x = Vec3::UnitZ().cross(z).normalized();
  Mat3 R;
  R.col(0) = x;
  R.col(1) = z.cross(x);
  R.col(2) = z;
  return make_pose(R, probe.shaft_origin_M);
}

hal::mock::PsmArmModel model_of(const control::PsmKinematics& kin) {
  hal::mock::PsmArmModel m;
  m.rows = kin.rows();
  m.tooltip_rotation = kin.tool().tooltip_rotation;
  m.actuator_to_joint = kin.tool().actuator_to_joint;
  return m;
}

control::ToolModel load_tool(const std::string& path) {
  if (path.empty()) return control::cadiere_forceps_400049();
  const io::DvrkToolFile f = io::read_dvrk_tool(path);
  if (f.tooltip_offset.topRightCorner<3, 1>().norm() > 1e-12) {
    throw io::InputError(path + ": \"tooltip-offset\" has a translation; the kinematics take a rotation only");
  }
  control::ToolModel t;
  t.name = f.name;
  t.rows = f.rows;
  t.tooltip_rotation = f.tooltip_offset.topLeftCorner<3, 3>();
  t.actuator_to_joint = f.actuator_to_joint;
  t.jaw_min = f.jaw_min;
  t.jaw_max = f.jaw_max;
  t.has_engage = f.has_engage;
  t.engage_lower = f.engage_lower;
  t.engage_upper = f.engage_upper;
  return t;
}

control::PsmKinematics load_kinematics(const std::string& tool_path, const std::string& arm_path) {
  const control::ToolModel tool = load_tool(tool_path);
  if (arm_path.empty()) return control::PsmKinematics(tool);
  return control::PsmKinematics(io::read_dvrk_psm_kinematics(arm_path).rows, tool);
}

control::ProbeGeometry load_probe(const std::string& path) {
  if (path.empty()) {
    const hal::mock::ProbeModel bench;
    return control::plate_probe_geometry(bench.marker, bench.body_height_m);
  }
  const io::ProbeFile f = io::read_probe_file(path);
  return {f.name, f.M_T_P};
}

MockArm make_mock_arm(const hal::mock::BenchConfig& cfg, std::uint64_t seed, bool model_errors,
                      const control::PsmKinematics& kin) {
  MockArm arm;
  arm.kin = kin;
  if (model_errors) arm.errors = hal::mock::seeded_model_errors(seed);
  arm.truth = hal::mock::PsmTrueArm(model_of(arm.kin), arm.errors);
  arm.E_T_M = marker_T_tip(cfg.probe).inverse();
  arm.C_T_B = cfg.C_T_M * arm.E_T_M.inverse() * arm.true_forward(arm.centre).inverse();
  return arm;
}

control::MarkerEstimate MarkerWatch::look(hal::mock::BenchWorld& world, control::MarkerTracker& tracker, double t_s,
                                          std::uint64_t frame, std::int64_t capture_ns) {
  world.render(t_s, frame, pair);
  cv::cvtColor(pair.left, grey, cv::COLOR_BGR2GRAY);
  return tracker.update(
      ImageView<const std::uint8_t>(grey.data, grey.cols, grey.rows, static_cast<std::ptrdiff_t>(grey.step), 1),
      capture_ns);
}

void finish_hand_eye(MockHandEye& r, const control::PsmKinematics& kin, int poses, bool refine, const MockArm* truth) {
  if (static_cast<int>(r.collection.samples.size()) < poses) {
    throw io::InputError("calibrate hand-eye: the marker was seen at only " +
                         std::to_string(r.collection.samples.size()) + " of " + std::to_string(r.collection.visited) +
                         " arm poses (wanted " + std::to_string(poses) +
                         "): reduce --poses or check that the probe is in view");
  }
  try {
    r.shah = control::solve_hand_eye_shah_robust(r.collection.samples, r.kept);
    r.solution = r.shah;
    if (refine) {
      std::vector<control::KinematicSample> ks;
      for (const std::size_t i : r.kept) ks.push_back({r.collection.joints[i], r.collection.samples[i].C_T_M});
      r.kinematic = control::refine_kinematics(ks, kin, r.shah);
      r.solution = r.kinematic->hand_eye;
    }
  } catch (const std::invalid_argument& e) {
    throw io::InputError(std::string("calibrate hand-eye: ") + e.what());
  }
  r.has_truth = truth != nullptr;
  if (truth == nullptr) return;
  const MockArm& arm = *truth;
  r.C_T_B = pose_error(arm.C_T_B, r.solution.C_T_B);
  r.E_T_M = pose_error(arm.E_T_M, r.solution.E_T_M);
  // The outer yaw offset d: A_1(q + d) = M Rz(d) M^-1 A_1(q) with M = Rx(alpha) Tx(a) of the first row;
  // the wrist yaw's: FK = FK' Rt^T Rz(d) Rt with Rt the tooltip rotation (the last row has D = 0).
  const auto& row0 = kin.rows()[0];
  const Pose M0 = make_pose(Eigen::AngleAxisd(row0.alpha, Vec3::UnitX()).toRotationMatrix(), Vec3::Zero()) *
                  make_pose(Mat3::Identity(), Vec3(row0.a, 0.0, 0.0));
  const Pose G = M0 * make_pose(Vec3::UnitZ(), arm.errors.joint_offset[0], Vec3::Zero()) * M0.inverse();
  const Mat3 Rt = kin.tool().tooltip_rotation;
  const Pose H =
      make_pose(Rt.transpose() * Eigen::AngleAxisd(arm.errors.joint_offset[5], Vec3::UnitZ()) * Rt, Vec3::Zero());
  r.observable_C_T_B = pose_error(arm.C_T_B * G, r.solution.C_T_B);
  r.observable_E_T_M = pose_error(H * arm.E_T_M, r.solution.E_T_M);
  r.shah_C_T_B = pose_error(arm.C_T_B, r.shah.C_T_B);
  r.shah_E_T_M = pose_error(arm.E_T_M, r.shah.E_T_M);
}

MockHandEye run_mock_hand_eye(std::uint64_t seed, int poses, bool model_errors, const control::PsmKinematics& kin,
                              bool refine) {
  hal::mock::BenchConfig cfg;
  cfg.motion = {hal::MotionKind::still, hal::Axis::x, seed};
  cfg.seed = seed;
  hal::mock::BenchWorld world(cfg);
  const MockArm arm = make_mock_arm(cfg, seed, model_errors, kin);
  const control::JointVector centre = arm.centre;
  control::JointVector q = centre;
  world.set_probe_source([&](double) { return arm.marker_in_camera(q); });
  control::MarkerTracker tracker(cfg.rig.camera);
  MarkerWatch watch;
  std::uint64_t frame = 0;
  control::HandEyeCollectionParams params;
  params.poses = poses;
  params.max_targets = 8 * poses + 20;
  params.seed = seed;
  const auto targets = control::hand_eye_targets(centre, kin, params);
  MockHandEye r;
  r.collection = control::collect_hand_eye(
      targets, kin, poses,
      [&](const control::JointVector& target, control::JointVector& measured) {
        if (!kin.check_limits(target).is_ok()) return false;
        q = target;
        measured = target;
        return true;
      },
      [&]() -> std::optional<Pose> {
        const auto e = watch.look(world, tracker, 0.04 * static_cast<double>(frame), frame,
                                  static_cast<std::int64_t>(frame) * 40'000'000);
        ++frame;
        if (!e.found) return std::nullopt;
        return e.C_T_M;
      });
  finish_hand_eye(r, kin, poses, refine, &arm);
  return r;
}

MockPivot run_mock_pivot(std::uint64_t seed, int poses, double max_tilt_deg, io::ScanRecorder* recorder) {
  hal::mock::BenchConfig cfg;
  cfg.motion = {hal::MotionKind::still, hal::Axis::x, seed};
  cfg.seed = seed;
  hal::mock::BenchWorld world(cfg);
  MockPivot r;
  r.truth = control::plate_probe_geometry(cfg.probe.marker, cfg.probe.body_height_m);
  // The contact frame at the start, and the pivot: its origin, fixed in the camera.
  const Pose C_T_P0 = cfg.C_T_M * r.truth.M_T_P;
  const Vec3 pivot = C_T_P0.translation();
  Pose C_T_M = cfg.C_T_M;
  world.set_probe_source([&](double) { return C_T_M; });
  control::MarkerTracker tracker(cfg.rig.camera);
  MarkerWatch watch;
  SplitMix64 rng(seed * 0x2545F4914F6CDD1DULL + 11);  // the same tilts on every machine
  auto uniform = [&rng]() { return rng.symmetric(); };
  std::vector<Pose> seen;
  const int max_targets = 4 * poses + 20;
  for (int k = 0; k < max_targets && static_cast<int>(seen.size()) < poses; ++k) {
    // A tilt about an axis across the face (in the contact frame's x-y plane) and a twist about its
    // normal, applied about the pivot.
    const double heading = kPi * uniform();
    const Vec3 across = C_T_P0.linear() * Vec3(std::cos(heading), std::sin(heading), 0.0);
    const Mat3 R = Eigen::AngleAxisd(deg_to_rad(max_tilt_deg) * uniform(), across).toRotationMatrix() *
                   Eigen::AngleAxisd(deg_to_rad(15.0) * uniform(), C_T_P0.linear().col(2)).toRotationMatrix();
    C_T_M = make_pose(R * cfg.C_T_M.linear(), pivot + R * (cfg.C_T_M.translation() - pivot));
    ++r.visited;
    const auto t_ns = static_cast<std::int64_t>(k) * 40'000'000;
    const auto e = watch.look(world, tracker, 1e-9 * static_cast<double>(t_ns), static_cast<std::uint64_t>(k), t_ns);
    if (recorder != nullptr &&
        !recorder->stereo(t_ns, {static_cast<std::uint64_t>(k), t_ns, true, watch.pair.left, watch.pair.right})) {
      throw io::InputError("calibrate pivot: --record " + recorder->path() + ": " + recorder->error());
    }
    if (!e.found) {
      ++r.unseen;
      continue;
    }
    seen.push_back(e.C_T_M);
    watch.pair.left.copyTo(r.fit.last_left);
    r.fit.last_C_T_M = e.C_T_M;
  }
  r.fit.camera = cfg.rig.camera;
  if (static_cast<int>(seen.size()) < poses) {
    throw io::InputError("calibrate pivot: the marker was seen at only " + std::to_string(seen.size()) + " of " +
                         std::to_string(r.visited) + " probe poses (wanted " + std::to_string(poses) +
                         "): reduce --poses or the tilt");
  }
  try {
    r.fit.result = control::pivot_calibration_robust(seen, &r.fit.kept);
  } catch (const std::invalid_argument& e) {
    throw io::InputError(std::string("calibrate pivot: ") + e.what());
  }
  r.contact_error_mm = m_to_mm((r.fit.result.p_M - r.truth.M_T_P.translation()).norm());
  r.pivot_error_mm = m_to_mm((r.fit.result.p_C - pivot).norm());
  return r;
}

}  // namespace ts::app
