// A dVRK tool description (sawIntuitiveResearchKit share/tool/*.json): the tool's three modified-DH
// rows (roll, wrist pitch, wrist yaw), the jaw's limits, the tooltip offset, the actuator-to-joint
// coupling of discs 1-4 and the tool-engage range. JSON with // and /* */ comments, as the dVRK
// ships them. Both layouts the dVRK has used are read:
//   "DH": {"links": [{"convention": "modified", "alpha", "A", "theta", "D", "type", "mode",
//                     "offset", "qmin", "qmax", "ftmax"}, ...]}
//   "DH": {"convention": "modified", "joints": [{"name", "alpha", "A", ...}, ...]}
// plus "jaw": {"qmin", "qmax"}, "tooltip-offset": 4x4, "coupling": {"ActuatorToJointPosition": 4x4},
// optional "tool-engage-position": {"lower": [4], "upper": [4]}. SI units (radians, metres).
// Only what the controller uses is read; unknown fields are ignored.
#pragma once

#include <Eigen/Dense>

#include <array>
#include <string>

#include "ts/kernels/geometry/modified_dh.hpp"

namespace ts::io {

struct DvrkToolFile {
  std::string name;                                ///< the file's stem (e.g. LARGE_NEEDLE_DRIVER_400006)
  std::array<kernels::geometry::DhRow, 3> rows{};  ///< roll, wrist pitch, wrist yaw
  double jaw_min = 0.0, jaw_max = 0.0;
  Eigen::Matrix4d tooltip_offset = Eigen::Matrix4d::Identity();
  Eigen::Matrix4d actuator_to_joint = Eigen::Matrix4d::Identity();  ///< discs 1-4 -> roll, pitch, yaw, jaw
  bool has_engage = false;
  std::array<double, 4> engage_lower{}, engage_upper{};
};

/// A dVRK PSM arm kinematics file (sawIntuitiveResearchKit share/kinematic/PSM.json): the arm's
/// three modified-DH rows (outer yaw and pitch revolute, insertion prismatic), in either "DH"
/// layout; the tool comes from its own file.
struct DvrkArmFile {
  std::string name;
  std::array<kernels::geometry::DhRow, 3> rows{};  ///< outer yaw, outer pitch, insertion
};
/// Throws InputError naming the file and the row and field on any problem.
[[nodiscard]] DvrkArmFile read_dvrk_psm_kinematics(const std::string& path);

/// Throws InputError naming the file and the field (and what it should be) on any problem: not
/// JSON, a convention other than "modified", not exactly three DH rows, a missing number, a
/// singular coupling, a tooltip offset whose rotation is not a rotation.
[[nodiscard]] DvrkToolFile read_dvrk_tool(const std::string& path);

}  // namespace ts::io
