// Probe servoing (paper Sec. III-B, eqs. 1-4): the scan plan on the reference frame, moved with the
// tissue, and the PBVS control law that turns the marker measurement into the arm's Cartesian goal
//     B_T_E* = B_T_E E_T_M M_T_C C_T_P P_T_P* P*_T_M* M*_T_E*                       (eq. 4)
// with C_T_P P_T_P* P*_T_M* = C_T_M*, the desired marker pose: the probe's contact frame P* on the
// moved plan point, its z along the inward surface normal, turned about the normal as the probe is
// now (the marker keeps facing the camera), pressed contact_offset_m along the normal; E_T_M from the
// hand-eye calibration; M*_T_E* = (E_T_M)^-1. The error of eq. 2 is M_T_M* = (C_T_M)^-1 C_T_M*.
// The marker pose is ~40 ms old: B_T_E is the arm's pose at the image's capture time (PoseHistory).
// Frames: C left camera, B PSM base, E end effector, M marker, P probe contact frame (origin on the
// transducer face's centre line at the face, z out of the face into the tissue). Metres, radians.
#pragma once

#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "ts/core/image.hpp"
#include "ts/core/keydot.hpp"
#include "ts/core/pose.hpp"
#include "ts/kernels/geometry/cloud.hpp"

namespace ts::control {

/// Where the probe touches the tissue, in the marker frame.
struct ProbeGeometry {
  std::string name;
  Pose M_T_P = Pose::Identity();
};
/// The bench world's probe: the KeyDot plate on the top face of a body `body_height_m` tall; the
/// contact frame under the plate's centre on the bottom face, z = -z_M (into the tissue), x = x_M.
[[nodiscard]] ProbeGeometry plate_probe_geometry(const KeyDot& marker = {}, double body_height_m = 0.010);

/// Pivot calibration of the probe's contact point: the operator rests the transducer face's centre on
/// a fixed point and rocks the probe; every marker pose satisfies C_T_M_i * p_M = p_C. Least squares
/// over [R_i  -I] [p_M; p_C] = -t_i gives the contact point in M (p_M) and the pivot in C (p_C).
struct PivotResult {
  Vec3 p_M = Vec3::Zero();  ///< the contact point in the marker frame
  Vec3 p_C = Vec3::Zero();  ///< the pivot in the camera frame
  double rms_mm = 0.0;      ///< |C_T_M_i p_M - p_C| RMS over the poses
};
/// Throws std::invalid_argument for fewer than 4 poses or rotations spanning less than 10 degrees
/// about two axes (the point would be undetermined), naming what to do.
[[nodiscard]] PivotResult pivot_calibration(std::span<const Pose> C_T_M);
/// pivot_calibration, then once more without the poses whose residual |C_T_M_i p_M - p_C| exceeds
/// max(3 x the median residual, floor_mm): a hand-rocked probe whose face slipped on the fixed
/// point for a moment. `kept` (when given) receives the indices of the poses the result uses. The
/// refit is skipped when it would leave fewer than 4 poses. Throws as pivot_calibration does.
[[nodiscard]] PivotResult pivot_calibration_robust(std::span<const Pose> C_T_M,
                                                   std::vector<std::size_t>* kept = nullptr, double floor_mm = 0.3);

/// Chooses the poses of a hand-rocked pivot from a stream of marker poses: a pose is taken when its
/// orientation differs by at least `min_separation_deg` from every pose taken before, so a probe
/// held still (or the same tilt visited again) adds no weight to one orientation.
class PivotPoseSelector {
 public:
  explicit PivotPoseSelector(double min_separation_deg = 2.0);
  /// True when C_T_M was taken.
  bool offer(const Pose& C_T_M);
  [[nodiscard]] const std::vector<Pose>& poses() const noexcept { return poses_; }
  /// The largest angle between the first pose taken and any other (deg); 0 with fewer than two.
  [[nodiscard]] double spread_deg() const noexcept { return spread_deg_; }

 private:
  double min_sep_rad_;
  std::vector<Pose> poses_;
  double spread_deg_ = 0.0;
};

/// The probe geometry with its contact point replaced by a pivot-calibrated one (orientation kept).
[[nodiscard]] ProbeGeometry with_contact_point(ProbeGeometry probe, const Vec3& p_M);

struct Waypoint {
  Vec3 p_C0 = Vec3::Zero();        ///< on the reference surface, reference camera frame (metres)
  Vec3 inward_C0 = Vec3::UnitZ();  ///< unit inward surface normal there
  /// The face goes this much deeper here than PbvsParams::contact_offset_m, so that the whole array
  /// couples (coupling_press); 0 for a point.
  double extra_press_m = 0.0;
};

struct ScanPlanParams {
  double spacing_m = 0.001;  ///< waypoints along the 3-D polyline
  int cloud_window = 11;     ///< robust point lifting (kernels::surface_point)
  int min_cloud_points = 5;
  /// With a tissue mask: a vertex needs this share of tissue pixels in the mask_window square
  /// around it (the segmentation has holes at specular highlights; background has none).
  int mask_window = 31;
  double min_tissue_fraction = 0.2;
};

/// Lifts a polyline of reference-image pixels (u, v) to the reference surface: each vertex through
/// kernels::surface_point, its normal as the median of the cloud-normal window around it; every
/// vertex is a waypoint, and between two of them waypoints every spacing_m from the first (the
/// last piece shorter), normals interpolated and renormalised.
/// Throws std::invalid_argument naming the vertex when one has no surface point or normal (outside
/// the tissue, in a hole of the cloud), when `tissue_mask` (optional, 0 = not tissue; the tissue
/// tracker's segmentation of the reference image) has less than min_tissue_fraction of tissue around
/// it, or when the polyline is empty.
[[nodiscard]] std::vector<Waypoint> build_scan_plan(std::span<const Eigen::Vector2d> polyline_px,
                                                    ImageView<const float> cloud, ImageView<const float> normals,
                                                    const kernels::RectifiedCamera& camera,
                                                    const ScanPlanParams& params = {},
                                                    ImageView<const std::uint8_t> tissue_mask = {});

/// How much deeper than `base_press_m` a flat linear array `face_width_m` long must press at waypoint
/// w for its whole length to touch the tissue: on a curved surface a face pressed at its centre only
/// touches where the surface comes within reach, and the columns beyond image nothing (a contact
/// edge that moves with every tenth of a millimetre of depth error). The array lies along x_C0
/// (projected normal to w.inward_C0) through w.p_C0; the reference surface is sampled every 1 mm
/// along it (kernels::surface_point through the camera ray of each sample; samples off the tissue
/// in `tissue_mask`, if given, or in holes of the cloud are skipped), and the deepest drop of the
/// surface below the face's plane, along the inward normal, is the press the array needs.
struct CouplingPress {
  double drop_m = 0.0;   ///< deepest drop of the surface below the face plane along the array
  double extra_m = 0.0;  ///< clamp(drop - base_press, 0, max_extra)
  int samples = 0;       ///< surface samples found along the array
  bool clamped = false;  ///< the array needs more than max_extra_m: its ends stay uncoupled
};
/// Throws std::invalid_argument for a non-positive width, negative presses or a cloud that is not
/// 3-channel.
[[nodiscard]] CouplingPress coupling_press(const Waypoint& w, const Vec3& x_C0, double face_width_m,
                                           double base_press_m, double max_extra_m, ImageView<const float> cloud,
                                           const kernels::RectifiedCamera& camera,
                                           ImageView<const std::uint8_t> tissue_mask = {}, int window = 11,
                                           int min_points = 5);

enum class ScanTask { hold, sweep };
/// The plan point at time t_s of the task: hold = the first waypoint always (the paper's
/// stability experiment); sweep = along the plan at speed_mps, then holding the last one.
[[nodiscard]] Waypoint plan_target(std::span<const Waypoint> plan, ScanTask task, double t_s, double speed_mps);

/// The visual servo's goal between two marker images, as the servo loop follows it: the end-effector
/// goal computed for goal_ns, moved on at the velocity v_B (base frame, m/s; the tissue's, so that
/// the 1.5 kHz setpoint follows a moving tissue smoothly instead of in 25 Hz steps) for the time
/// since then, at most max_carry_s (a goal that is not renewed stops); before goal_ns it is the
/// goal itself. The rotation is held.
[[nodiscard]] Pose carried_goal(const Pose& B_T_E_goal, const Vec3& v_B, std::int64_t goal_ns, std::int64_t now_ns,
                                double max_carry_s) noexcept;

struct PbvsParams {
  double contact_offset_m = 0.001;  ///< press the face this far into the tissue along the normal
  /// The deepest press allowed in all (contact_offset_m plus a waypoint's coupling press).
  double max_press_m = 0.003;
  double max_speed_mps = 0.010;                     ///< step limit of the goal's translation per second
  double max_angular_speed_rps = deg_to_rad(30.0);  ///< and of its rotation
};

struct PbvsOutput {
  Pose B_T_E_star = Pose::Identity();  ///< eq. 4, unlimited
  Pose B_T_E_goal = Pose::Identity();  ///< the step towards it from the previous goal within the limits
  Pose C_T_M_star = Pose::Identity();
  double error_mm = 0.0;   ///< |translation| of M_T_M* (eq. 2)
  double error_deg = 0.0;  ///< rotation angle of M_T_M*
  bool limited = false;    ///< the goal was clipped by a rate limit
};

class PbvsController {
 public:
  PbvsController(const Pose& E_T_M, ProbeGeometry probe, PbvsParams params = {});

  /// The desired contact frame C_T_P* on a plan waypoint moved by the tissue pose
  /// T_now_init, turned about the normal like the probe's contact frame now (C_T_P_now), and moved
  /// the waypoint's extra_press_m along the inward normal (step() presses contact_offset_m more).
  [[nodiscard]] Pose desired_contact(const Waypoint& w, const Pose& T_now_init, const Pose& C_T_P_now) const;

  /// One cycle: C_T_M measured at capture time, B_T_E at that time (PoseHistory), the desired
  /// contact frame, the previous goal (the arm's current setpoint) and the cycle time dt_s > 0.
  [[nodiscard]] PbvsOutput step(const Pose& C_T_M, const Pose& B_T_E_at_capture, const Pose& C_T_P_star,
                                const Pose& previous_goal, double dt_s) const;

  [[nodiscard]] const ProbeGeometry& probe() const noexcept { return probe_; }
  [[nodiscard]] const PbvsParams& params() const noexcept { return p_; }

 private:
  Pose E_T_M_;
  ProbeGeometry probe_;
  PbvsParams p_;
};

}  // namespace ts::control
