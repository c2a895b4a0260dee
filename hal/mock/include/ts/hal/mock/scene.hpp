// The bench world's scene: the silicone liver phantom on its motion platform, the pick-up probe
// with its KeyDot marker and the instrument shaft, seen by the dVRK stereo endoscope (paper
// Sec. IV-A).
//
// Frames (all right-handed, metres):
//   C  left camera of the rectified endoscope pair: x right, y down, z forward (optical axis).
//      The right camera is at (+baseline, 0, 0) in C with the same orientation.
//   T  tissue: origin at the centre of the phantom's rim, x along its 80 mm width, y along its
//      60 mm depth, z out of the tissue (towards the camera). The surface is z = height(x, y).
//   S  motion platform: equal to T at rest; TissueMotion (hal/motion) moves T in S, so at time t
//      C_T_T(t) = C_T_S * motion.pose(t).
//   M  KeyDot marker plate: origin at the centre of circle (row 0, column 0), x along a row, y
//      across rows, z out of the plate (towards the camera when it faces it). Circle (i, j) of the
//      3 rows of 7 is at ((2j + i % 2) s, i s, 0), s = 2.5 mm (tracking_anchor.md section 5).
//   P  probe: the plate sits on the probe body's top face; M = P here (the plate is the top face).
#pragma once

#include <opencv2/core.hpp>

#include <array>
#include <cstdint>
#include <string>

#include "ts/core/keydot.hpp"
#include "ts/core/pose.hpp"
#include "ts/kernels/geometry/cloud.hpp"

namespace ts::hal::mock {

/// The rectified dVRK endoscope of the shared in-vivo calibration
/// (calibration_720x576.yaml rectified with io::compute_rectification: f 630.09 px, baseline
/// 4.1435 mm, 720x576). A test checks these numbers against the file.
struct EndoscopeRig {
  kernels::RectifiedCamera camera{630.092834f, 361.011749f, 292.688843f, 0.004143459f, 0.0f};
  int width_px = 720;
  int height_px = 576;
};

/// A dome-like height field with gentle lobes: z = dome * cos^2(pi/2 r) + ripple terms, with r the
/// elliptical radius (1 at the rim), flat (z = 0) outside the rim.
struct PhantomShape {
  double width_m = 0.080;
  double depth_m = 0.060;
  double dome_m = 0.010;     ///< height of the centre above the rim
  double ripple_m = 0.0008;  ///< amplitude of the lobes
  double ripple_period_m = 0.018;
};

class Phantom {
 public:
  /// `texture`: an 8-bit BGR image mapped over the whole patch (u along x, v along y).
  /// Throws std::invalid_argument on an empty or non-BGR texture or a degenerate shape.
  Phantom(const PhantomShape& shape, cv::Mat texture);

  [[nodiscard]] double height(double x, double y) const noexcept;
  /// Unit normal of the surface at (x, y), in T.
  [[nodiscard]] Vec3 normal(double x, double y) const noexcept;
  /// The surface point at (x, y), in T.
  [[nodiscard]] Vec3 point(double x, double y) const noexcept { return {x, y, height(x, y)}; }
  [[nodiscard]] bool contains(double x, double y) const noexcept {
    return std::abs(x) <= 0.5 * shape_.width_m && std::abs(y) <= 0.5 * shape_.depth_m;
  }
  [[nodiscard]] const PhantomShape& shape() const noexcept { return shape_; }
  [[nodiscard]] const cv::Mat& texture() const noexcept { return texture_; }

 private:
  PhantomShape shape_;
  cv::Mat texture_;
};

/// The KeyDot plate (ts/core/keydot.hpp): 3 rows of 7 black circles on a white plate.
using KeyDot = ts::KeyDot;

/// The pick-up probe: a box under the plate (the plate is its top face) and the instrument shaft
/// that holds it, leaving the probe's back end along `shaft_direction_M`.
struct ProbeModel {
  KeyDot marker;
  double body_height_m = 0.010;  ///< below the plate (along -z of M)
  double shaft_radius_m = 0.0042;
  double shaft_length_m = 0.150;
  Vec3 shaft_origin_M{0.039, 0.00250, -0.006};  ///< where the grasper holds the probe (its back end)
  Vec3 shaft_direction_M{0.85, -0.50, 0.06};    ///< out of view (normalised when used)
};

/// Everything that moves, at one instant.
struct SceneState {
  Pose C_T_T = Pose::Identity();  ///< tissue in the left camera
  Pose C_T_M = Pose::Identity();  ///< marker plate (= probe) in the left camera
  bool probe_visible = true;
};

/// Surface labels of the rendered pixels.
enum class Label : std::uint8_t {
  background = 0,
  tissue = 1,
  probe = 2,
  marker = 3,
  shaft = 4,
  platform = 5,
  instrument = 6,  ///< an occluding instrument (a bench fault)
};

/// The bench's default set-up: the tissue 62-72 mm in front of the camera (dome top to rim),
/// viewed obliquely (25 degrees); the probe hovering over the tissue with its plate facing the
/// camera.
[[nodiscard]] Pose default_camera_T_stage();
[[nodiscard]] Pose default_camera_T_marker();

/// The default texture (a frame of the shared in-vivo clip, in the project's tests/data); throws
/// io::InputError naming the path if it cannot be read.
[[nodiscard]] cv::Mat load_texture(const std::string& path = "");
[[nodiscard]] std::string default_texture_path();

}  // namespace ts::hal::mock
