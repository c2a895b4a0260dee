// The hand-eye calibration file written by `tissue-scan calibrate hand-eye` and read by the scan:
// OpenCV FileStorage YAML with
//   C_T_B   4x4, the PSM base in the left camera (metres)
//   E_T_M   4x4, the marker on the end effector (metres)
//   poses, rms_rotation_deg, rms_translation_mm   how it was obtained
//   method ("shah" or "shah+kinematic"), created (ISO 8601 UTC), source ("mock" or the arm's name)
//   joint_offsets (6: rad, the insertion's m), shaft_length_m, wrist_link_m: the kinematic
//     calibration's corrections of the arm's nominal model (control::KinematicCorrections; absent
//     in files from before it, read as zero)
// Rotation blocks are checked to be rotations (orthonormal, det +1, to 1e-6) on reading.
#pragma once

#include <array>
#include <string>

#include "ts/core/pose.hpp"

namespace ts::io {

struct HandEyeFile {
  Pose C_T_B = Pose::Identity();
  Pose E_T_M = Pose::Identity();
  int poses = 0;
  double rms_rotation_deg = 0.0;
  double rms_translation_mm = 0.0;
  std::string method = "shah";
  std::string source;
  std::string created;                    ///< filled in by write_hand_eye_file when empty
  std::array<double, 6> joint_offsets{};  ///< rad (the insertion's m), added to the nominal DH offsets
  double shaft_length_m = 0.0;
  double wrist_link_m = 0.0;
};

/// Throws InputError naming the file when it cannot be written.
void write_hand_eye_file(const std::string& path, HandEyeFile file);
/// Throws InputError naming the file and the field on any problem.
[[nodiscard]] HandEyeFile read_hand_eye_file(const std::string& path);

}  // namespace ts::io
