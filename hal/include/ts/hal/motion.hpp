// Tissue motion: the one implementation behind the bench world's moving phantom and the CAN
// motion platform (paper Sec. IV-A, Table I).
//
// pose(t) is T_rest_now: it maps a tissue point expressed at rest (t = 0) to where it is at time t,
// in the stage frame S (axes x, y, z of the platform's motors), rotations about the tissue frame's
// origin. pose(0) is the identity for every kind. Metres, radians, seconds.
//   static      no motion
//   profile1    1.5 sin(2 pi t / 3) mm along one axis (3 s period, 3 mm peak to peak)
//   profile2    1.5 sin(2 pi t / 5) mm (5 s, 3 mm)
//   profile3    2.5 sin(2 pi t / 5) mm (5 s, 5 mm)
//               (along x, y or z; or `xyz`: the profile's sinusoid on all three axes at once, each
//               with a seeded share of the amplitude (a random unit direction) and its own seeded
//               phase: the paper's per-profile "free-form", a random combination of x, y and z)
//   free-form   a seeded random smooth combination on all three axes: per axis three sinusoids
//               (0.05-0.4 Hz), at most 5 mm peak to peak per axis, at most 6 mm/s, and a rotation of
//               at most 5 degrees (bounds guaranteed by construction, not by clipping)
//   in-hand     a seeded slow rotation about all three axes of at most 10 degrees (the paper's
//               hand-held trial), no translation
// A 3-axis platform realises the translation only; the bench world applies the full pose.
#pragma once

#include <array>
#include <cstdint>
#include <string>

#include "ts/core/pose.hpp"

namespace ts::hal {

enum class MotionKind : std::uint8_t { still, profile1, profile2, profile3, free_form, in_hand };
enum class Axis : std::uint8_t { x = 0, y = 1, z = 2, xyz = 3 };

/// "static", "profile1".."profile3", "free-form", "in-hand"; throws io::InputError otherwise.
[[nodiscard]] MotionKind parse_motion_kind(const std::string& text);
[[nodiscard]] std::string to_string(MotionKind k);
/// "x", "y", "z", "xyz"; throws io::InputError otherwise.
[[nodiscard]] Axis parse_axis(const std::string& text);

struct MotionSpec {
  MotionKind kind = MotionKind::profile3;
  Axis axis = Axis::x;     ///< profiles only
  std::uint64_t seed = 1;  ///< free-form, in-hand and the profiles along xyz
};

class TissueMotion {
 public:
  explicit TissueMotion(const MotionSpec& spec);

  /// T_rest_now at t_s >= 0 (see the header comment).
  [[nodiscard]] Pose pose(double t_s) const;
  /// Translational velocity (m/s) at t_s, exact derivative of pose(t).translation().
  [[nodiscard]] Vec3 velocity(double t_s) const;
  [[nodiscard]] const MotionSpec& spec() const noexcept { return spec_; }
  /// One line for logs and reports, e.g. "profile1 along x: 1.5 sin(2 pi t / 3 s) mm".
  [[nodiscard]] std::string describe() const;

 private:
  struct Wave {
    double amplitude;  ///< m or rad
    double omega;      ///< rad/s
    double phase;      ///< rad
  };
  static constexpr int kWaves = 3;
  using Channel = std::array<Wave, kWaves>;  // value(t) = sum a (sin(w t + p) - sin p)

  [[nodiscard]] static double value(const Channel& c, double t);
  [[nodiscard]] static double rate(const Channel& c, double t);

  MotionSpec spec_;
  std::array<Channel, 3> translation_{};
  std::array<Channel, 3> rotation_{};  ///< rotation vector components
};

}  // namespace ts::hal
