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
/// The probe geometry with its contact point replaced by a pivot-calibrated one (orientation kept).
[[nodiscard]] ProbeGeometry with_contact_point(ProbeGeometry probe, const Vec3& p_M);

struct Waypoint {
  Vec3 p_C0 = Vec3::Zero();        ///< on the reference surface, reference camera frame (metres)
  Vec3 inward_C0 = Vec3::UnitZ();  ///< unit inward surface normal there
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

enum class ScanTask { hold, sweep };
/// The plan point at time t_s of the task: hold = the first waypoint always (the paper's
/// stability experiment); sweep = along the plan at speed_mps, then holding the last one.
[[nodiscard]] Waypoint plan_target(std::span<const Waypoint> plan, ScanTask task, double t_s, double speed_mps);

struct PbvsParams {
  double contact_offset_m = 0.001;                  ///< press the face this far into the tissue along the normal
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
  /// T_now_init, turned about the normal like the probe's contact frame now (C_T_P_now).
  [[nodiscard]] Pose desired_contact(const Waypoint& w, const Pose& T_now_init, const Pose& C_T_P_now) const;

  /// One cycle: C_T_M measured at capture time, B_T_E at that time (PoseHistory), the desired
  /// contact frame, the previous goal (the arm's current setpoint) and the cycle time dt_s > 0.
  [[nodiscard]] PbvsOutput step(const Pose& C_T_M, const Pose& B_T_E_at_capture, const Pose& C_T_P_star,
                                const Pose& previous_goal, double dt_s) const;

  [[nodiscard]] const ProbeGeometry& probe() const noexcept { return probe_; }

 private:
  Pose E_T_M_;
  ProbeGeometry probe_;
  PbvsParams p_;
};

}  // namespace ts::control
