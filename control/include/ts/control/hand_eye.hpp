// Hand-eye calibration of the probe marker and the camera (paper Sec. III-B): from N pairs of
// (B_T_E from the arm's kinematics, C_T_M from the marker tracker) find C_T_B (the PSM base in the
// camera) and E_T_M (the marker on the end effector), with
//     C_T_M_i = C_T_B * B_T_E_i * E_T_M        for every pose i.
// This is the robot-world/hand-eye problem A_i X = Z B_i with A_i = C_T_M_i, X = M_T_E, Z = C_T_B,
// B_i = B_T_E_i, solved by Shah's Kronecker-product method (M. Shah, "Solving the robot-world /
// hand-eye calibration problem using the Kronecker product", J. Mechanisms Robotics 5(3), 2013):
// the rotations from the leading singular vectors of sum_i kron(R_B_i, R_A_i) (scaled to
// determinant 1 and projected onto SO(3)), then both translations by linear least squares.
// OpenCV's calibrateRobotWorldHandEye(CALIB_ROBOT_WORLD_HAND_EYE_SHAH) solves the same problem; the
// tests compare the two.
#pragma once

#include <cstdint>
#include <functional>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "ts/control/psm_kinematics.hpp"
#include "ts/core/pose.hpp"

namespace ts::control {

struct HandEyeSample {
  Pose B_T_E;  ///< end effector in the PSM base (kinematics, measured_cp)
  Pose C_T_M;  ///< marker in the camera (MarkerTracker), at the same instant
};

/// Whether a set of poses can determine the calibration: it needs at least 3 poses and rotations
/// of the end effector about at least two clearly different axes (pure translations, or rotations
/// about one axis only, leave part of the solution free).
struct PoseDiversity {
  bool ok = false;
  double max_rotation_deg = 0.0;  ///< largest rotation between two poses
  double axis_spread_deg = 0.0;   ///< largest angle between the axes of two such rotations
  std::string reason;             ///< what is missing and what to do, when not ok
};
/// min_rotation_deg: relative rotations smaller than this do not count; min_axis_spread_deg: the
/// least angle between two counted rotation axes.
[[nodiscard]] PoseDiversity pose_diversity(std::span<const HandEyeSample> samples, double min_rotation_deg = 10.0,
                                           double min_axis_spread_deg = 20.0);

struct HandEyeResult {
  Pose C_T_B = Pose::Identity();
  Pose E_T_M = Pose::Identity();
  int poses = 0;
  /// Residuals of C_T_M_i against C_T_B B_T_E_i E_T_M over the poses: RMS rotation (deg) and
  /// translation (mm).
  double rms_rotation_deg = 0.0;
  double rms_translation_mm = 0.0;
  PoseDiversity diversity;
};

/// Shah's solution. Throws std::invalid_argument naming what is wrong (fewer than 3 samples,
/// non-finite poses, a degenerate pose set: the pose_diversity() reason).
[[nodiscard]] HandEyeResult solve_hand_eye_shah(std::span<const HandEyeSample> samples);

/// Shah's solution without the poses that do not fit it (a marker pose the tracker got wrong spoils
/// every rotation of a least-squares solution): while the worst pose's residual exceeds
/// max_rotation_deg or max_translation_mm, and more than min_poses would remain, that pose is left
/// out and the rest solved again. The thresholds are well above what unmodelled joint offsets leave
/// (tenths of a degree, a millimetre). `kept` gets the indices (into samples) of the poses used.
/// Throws like solve_hand_eye_shah.
[[nodiscard]] HandEyeResult solve_hand_eye_shah_robust(std::span<const HandEyeSample> samples,
                                                       std::vector<std::size_t>& kept, double max_rotation_deg = 1.5,
                                                       double max_translation_mm = 3.0, std::size_t min_poses = 6);

/// The spread of arm poses the collection visits: rotations about the shaft (roll) and across it
/// (wrist pitch and yaw), small outer yaw / pitch and insertion changes around a centre
/// configuration, so that the marker stays in view while the rotations span several axes
/// (Cartucho/dvrk_calib_hand_eye: >= 15 poses, rotate the tool about the shaft between poses).
struct HandEyeCollectionParams {
  int poses = 15;             ///< samples wanted
  int max_targets = 60;       ///< targets tried before giving up
  double roll_deg = 40.0;     ///< +- about the shaft
  double wrist_deg = 30.0;    ///< +- wrist pitch and yaw
  double outer_deg = 10.0;    ///< +- outer yaw and pitch
  double insertion_mm = 8.0;  ///< +- insertion
  std::uint64_t seed = 1;
};

/// Seeded joint targets around `centre` (clamped to the joint limits of `kin`).
[[nodiscard]] std::vector<JointVector> hand_eye_targets(const JointVector& centre, const PsmKinematics& kin,
                                                        const HandEyeCollectionParams& params);

struct HandEyeCollection {
  std::vector<HandEyeSample> samples;
  std::vector<JointVector> joints;  ///< the measured joints of each sample (for refine_kinematics)
  int visited = 0;                  ///< targets the arm reached
  int unseen = 0;                   ///< of those, how many had no marker pose
};

/// Visits targets until params.poses samples are collected: move(q, measured) moves the arm and
/// returns false when the target was refused (skipped); observe() returns the marker pose seen at
/// the arm's position (nullopt when not found); the sample's B_T_E is kin.forward(measured).
[[nodiscard]] HandEyeCollection collect_hand_eye(std::span<const JointVector> targets, const PsmKinematics& kin,
                                                 int wanted,
                                                 const std::function<bool(const JointVector&, JointVector&)>& move,
                                                 const std::function<std::optional<Pose>()>& observe);

/// Kinematic calibration on top of the hand-eye one. A hand-eye solution alone cannot absorb offsets
/// of the joints between the base and the tool (the outer pitch, the insertion, the roll, the wrist
/// pitch: their effect on the tip changes with the other joints), so they stay in its C_T_B and
/// E_T_M. This refines C_T_B, E_T_M and those offsets together: maximum a posteriori over
///     C_T_M_i = C_T_B * FK(q_i; corrections) * E_T_M,
/// residuals the rotation vector and translation of (C_T_B FK E_T_M)^-1 C_T_M_i scaled by the marker's
/// noise, each correction with a zero-mean Gaussian prior, Levenberg-Marquardt from Shah's solution.
///
/// What it cannot identify, by the geometry of the PSM (dvrk_protocol.md section 7), is fixed at 0:
/// - the outer yaw's offset is a rotation about the base's first axis, the same for every pose: any
///   value is matched exactly by turning C_T_B. C_T_B therefore carries it, and its error against
///   a ground truth is at least that offset (the base frame it gives is the one the arm's zero
///   defines);
/// - the wrist yaw's offset is a rotation about the last axis, absorbed by E_T_M the same way;
/// - the shaft length moves the tip along the insertion axis exactly as the insertion offset does:
///   the two are one correction (reported as the insertion's).
struct KinematicSample {
  JointVector q{};                ///< measured joints
  Pose C_T_M = Pose::Identity();  ///< marker in the camera at the same instant
};

struct KinematicCalibrationParams {
  double marker_rotation_sigma_deg = 0.2;    ///< the marker pose's noise (PnP)
  double marker_translation_sigma_mm = 0.3;  ///< (and of the arm's repeatability)
  double joint_offset_prior_deg = 1.0;       ///< prior 1-sigma of the outer pitch, roll and wrist pitch offsets
  double insertion_prior_mm = 2.0;           ///< of the insertion offset (with the shaft length)
  double wrist_link_prior_mm = 0.5;          ///< of the wrist link's length error
  int max_iterations = 60;
};

struct KinematicCalibration {
  HandEyeResult hand_eye;            ///< C_T_B and E_T_M with the corrections; residuals with them
  KinematicCorrections corrections;  ///< joints 2-5 and the wrist link (joints 1 and 6, the shaft: 0)
  KinematicCorrections sigma;        ///< 1-sigma of each identified correction (posterior, linearised)
  int iterations = 0;
};

/// Throws std::invalid_argument for fewer than 6 samples (the 17 unknowns need at least 3 poses'
/// worth of constraints beyond the priors, and more to be meaningful; 15 or more recommended),
/// non-finite input, or a pose set that fails pose_diversity().
[[nodiscard]] KinematicCalibration refine_kinematics(std::span<const KinematicSample> samples,
                                                     const PsmKinematics& nominal, const HandEyeResult& initial,
                                                     const KinematicCalibrationParams& params = {});

}  // namespace ts::control
