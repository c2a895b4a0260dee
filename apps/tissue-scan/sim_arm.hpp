// The simulated arm of the bench world, shared by `calibrate hand-eye --hal mock` and `scan --hal
// mock`: where the PSM base is in the camera (C_T_B), how the probe's marker sits on the tool tip
// (E_T_M), and the arm's true kinematics (hal::mock::PsmTrueArm), which carry seeded model errors the
// controller is not told (hal::mock::seeded_model_errors: joint offsets up to +-0.5 deg, insertion
// offset up to +-1 mm, shaft and wrist link length errors; the controller uses the nominal
// kinematics). The bench world renders the probe at C_T_M = C_T_B * B_T_E_true(q) * E_T_M.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "ts/control/hand_eye.hpp"
#include "ts/control/marker_tracker.hpp"
#include "ts/control/psm_kinematics.hpp"
#include "ts/control/servoing.hpp"
#include "ts/hal/mock/bench_world.hpp"
#include "ts/hal/mock/psm_plant.hpp"
#include "ts/io/scan_record.hpp"

namespace ts::app {

/// The tool tip frame E in the probe's marker frame M: at the grasp point (the probe's back end),
/// z into the probe along the shaft (the tool points at what it holds), x across it.
[[nodiscard]] Pose marker_T_tip(const hal::mock::ProbeModel& probe);

/// The PSM's tool: a dVRK tool JSON file (io::read_dvrk_tool), or the built-in Cadiere forceps
/// 400049 (the paper's) for an empty path. Throws io::InputError naming the file on a bad one, and
/// for a tooltip offset with a translation (the kinematics take its rotation only).
[[nodiscard]] control::ToolModel load_tool(const std::string& path);
/// The PSM's kinematics: the arm's rows from a dVRK arm kinematics file (`--kinematics`, default the
/// Classic PSM's) and the tool from its file (`--tool`, default the Cadiere forceps). Throws
/// io::InputError naming the file.
[[nodiscard]] control::PsmKinematics load_kinematics(const std::string& tool_path, const std::string& arm_path);

/// The probe: a probe description file (io::read_probe_file; throws io::InputError naming the file),
/// or the bench world's KeyDot plate probe for an empty path.
[[nodiscard]] control::ProbeGeometry load_probe(const std::string& path);

/// The nominal PSM model of the controller's kinematics, as the bench world's plant takes it.
[[nodiscard]] hal::mock::PsmArmModel model_of(const control::PsmKinematics& kin);

struct MockArm {
  control::PsmKinematics kin;  ///< nominal: what the controller knows
  hal::mock::PsmModelErrors errors;
  hal::mock::PsmTrueArm truth;                                 ///< the real arm
  control::JointVector centre{0.0, 0.0, 0.12, 0.0, 0.0, 0.0};  ///< where the marker is at cfg.C_T_M
  Pose E_T_M = Pose::Identity();
  Pose C_T_B = Pose::Identity();
  /// B_T_E of the real arm at joints q.
  [[nodiscard]] Pose true_forward(const control::JointVector& q) const { return truth.forward(q); }
  /// C_T_M of the real arm at joints q.
  [[nodiscard]] Pose marker_in_camera(const control::JointVector& q) const { return C_T_B * true_forward(q) * E_T_M; }
};

/// The arm of seed `seed` (SplitMix64 model errors, identical everywhere), placed so that at
/// `centre` the marker is at cfg.C_T_M.
[[nodiscard]] MockArm make_mock_arm(const hal::mock::BenchConfig& cfg, std::uint64_t seed, bool model_errors,
                                    const control::PsmKinematics& kin = control::PsmKinematics{});

/// The bench camera watching the probe: render frame `frame` at t_s, the tracker on its grey left
/// image (buffers kept between calls).
struct MarkerWatch {
  hal::mock::RenderedPair pair;
  cv::Mat grey;
  control::MarkerEstimate look(hal::mock::BenchWorld& world, control::MarkerTracker& tracker, double t_s,
                               std::uint64_t frame, std::int64_t capture_ns);
};

struct MockHandEye {
  control::HandEyeResult solution;  ///< what the run uses: the kinematic calibration's, else Shah's
  control::HandEyeResult shah;      ///< Shah's solution with the nominal kinematics
  std::optional<control::KinematicCalibration> kinematic;  ///< when refined
  control::HandEyeCollection collection;
  std::vector<std::size_t> kept;     ///< the collected poses the solution uses (the others did not fit)
  PoseError C_T_B, E_T_M;            ///< of `solution`, against the simulator's truth
  PoseError shah_C_T_B, shah_E_T_M;  ///< of Shah's
  /// Of `solution`, against the truth with the offsets no camera can observe moved into it: the
  /// outer yaw's into C_T_B, the wrist yaw's into E_T_M (control::refine_kinematics). The error
  /// the calibration itself makes; C_T_B above is this plus the arm's outer yaw offset.
  PoseError observable_C_T_B, observable_E_T_M;
  bool has_truth = true;  ///< false on a real arm with a real camera: the errors above are not known
};
/// Solves a collection (r.collection): Shah's method, leaving out the poses that do not fit, then
/// (refine) the kinematic calibration; with `truth` (the bench arm the poses were collected on) the
/// errors against it. Throws io::InputError when fewer than `poses` samples show the marker or the
/// solution is refused.
void finish_hand_eye(MockHandEye& r, const control::PsmKinematics& kin, int poses, bool refine, const MockArm* truth);
/// Hand-eye calibration on a still bench world of `seed`: the arm visits the collection targets
/// (reaching each exactly: the plant is not in this loop), the marker tracker watches the rendered
/// probe, Shah's method solves, and (refine) the kinematic calibration refines C_T_B, E_T_M and the
/// arm's joint offsets together. Throws io::InputError when too few poses show the marker.
[[nodiscard]] MockHandEye run_mock_hand_eye(std::uint64_t seed, int poses, bool model_errors,
                                            const control::PsmKinematics& kin = control::PsmKinematics{},
                                            bool refine = true);

/// What a pivot collection solved (on the bench or through the endoscope), with the last image
/// that showed the marker for `calibrate pivot --snapshot`.
struct PivotFit {
  control::PivotResult result;
  std::vector<std::size_t> kept;  ///< the poses the solution uses (control::pivot_calibration_robust)
  cv::Mat last_left;              ///< the last rectified left image the marker was seen in (BGR), and its pose
  Pose last_C_T_M = Pose::Identity();
  kernels::RectifiedCamera camera;  ///< the rectified left camera of those images
};

struct MockPivot {
  PivotFit fit;
  control::ProbeGeometry truth;  ///< the bench probe's contact frame
  int visited = 0, unseen = 0;
  double contact_error_mm = 0.0;  ///< |p_M - truth|
  double pivot_error_mm = 0.0;    ///< |p_C - truth|
};
/// Pivot calibration on a still bench world of `seed`: the probe rests its contact point on a fixed
/// point and is rocked about it through `poses` seeded tilts (up to max_tilt_deg from the start,
/// about axes across the face, with a twist about the face normal); the marker tracker watches the
/// rendered probe and control::pivot_calibration_robust solves. With `recorder`, every rendered pair
/// goes to it (stereo records,
/// 25 Hz capture times from 0), so the run can be replayed as a live one (`--stereo record:FILE`).
/// Throws io::InputError when too few poses show the marker or the solution is refused.
[[nodiscard]] MockPivot run_mock_pivot(std::uint64_t seed, int poses, double max_tilt_deg = 25.0,
                                       io::ScanRecorder* recorder = nullptr);

}  // namespace ts::app
