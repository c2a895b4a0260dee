#include "ts/io/dvrk_tool.hpp"

#include <cmath>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <numbers>

#include "ts/io/errors.hpp"
#include "ts/io/json_output.hpp"

namespace ts::io {
namespace {

using nlohmann::json;

/// The dVRK writes pi/2 as 1.5708 and its parser snaps it (cisst robModifiedDH): so do we.
double snap_half_pi(double v) {
  constexpr double kHalfPi = std::numbers::pi / 2.0;
  return std::abs(std::abs(v) - kHalfPi) < 1e-4 ? std::copysign(kHalfPi, v) : v;
}

double number(const json& j, const char* key, const std::string& where) {
  const auto it = j.find(key);
  if (it == j.end() || !it->is_number()) {
    throw InputError(where + ": \"" + key + "\" is missing or not a number");
  }
  const double v = it->get<double>();
  if (!std::isfinite(v)) {
    throw InputError(where + ": \"" + key + "\" is not finite");
  }
  return v;
}

Eigen::Matrix4d matrix4(const json& j, const std::string& where) {
  if (!j.is_array() || j.size() != 4) {
    throw InputError(where + " must be a 4x4 array of numbers");
  }
  Eigen::Matrix4d m;
  for (int r = 0; r < 4; ++r) {
    const json& row = j[static_cast<std::size_t>(r)];
    if (!row.is_array() || row.size() != 4) {
      throw InputError(where + " must be a 4x4 array of numbers (row " + std::to_string(r + 1) + ")");
    }
    for (int c = 0; c < 4; ++c) {
      const json& v = row[static_cast<std::size_t>(c)];
      if (!v.is_number() || !std::isfinite(v.get<double>())) {
        throw InputError(where + ": entry (" + std::to_string(r + 1) + ", " + std::to_string(c + 1) +
                         ") is not a finite number");
      }
      m(r, c) = v.get<double>();
    }
  }
  return m;
}

std::array<double, 4> vector4(const json& j, const std::string& where) {
  if (!j.is_array() || j.size() != 4) {
    throw InputError(where + " must be an array of 4 numbers");
  }
  std::array<double, 4> v{};
  for (std::size_t i = 0; i < 4; ++i) {
    if (!j[i].is_number()) {
      throw InputError(where + ": entry " + std::to_string(i + 1) + " is not a number");
    }
    v[i] = j[i].get<double>();
  }
  return v;
}

/// The "DH" rows of a dVRK kinematics file (both layouts), modified convention; prismatic[i] says
/// what row i must be.
void read_dh_rows(const json& doc, const std::string& path, const char* what, const char* names,
                  const std::array<bool, 3>& prismatic, std::array<kernels::geometry::DhRow, 3>& rows) {
  const auto dh = doc.find("DH");
  if (dh == doc.end() || !dh->is_object()) {
    throw InputError(path + ": \"DH\" is missing (" + what + ")");
  }
  const bool has_joints = dh->contains("joints");
  if (!has_joints && !dh->contains("links")) {
    throw InputError(path + ": \"DH\" has neither \"joints\" nor \"links\"");
  }
  std::string top_convention;
  if (has_joints) {
    if (!dh->contains("convention") || !(*dh)["convention"].is_string()) {
      throw InputError(path + ": \"DH\": \"convention\" is missing (\"modified\")");
    }
    top_convention = (*dh)["convention"].get<std::string>();
  }
  const json& links = dh->at(has_joints ? "joints" : "links");
  if (!links.is_array() || links.size() != 3) {
    throw InputError(path + ": \"DH\" must list exactly 3 rows " + names + "; it lists " +
                     std::to_string(links.is_array() ? links.size() : 0));
  }
  for (std::size_t i = 0; i < 3; ++i) {
    const json& l = links[i];
    const std::string where = path + ": DH row " + std::to_string(i + 1);
    if (!l.is_object()) {
      throw InputError(where + " is not an object");
    }
    const std::string convention =
        l.contains("convention") && l["convention"].is_string() ? l["convention"].get<std::string>() : top_convention;
    if (convention != "modified") {
      throw InputError(where + ": convention '" + convention + "' is not supported (only \"modified\")");
    }
    const std::string type = l.contains("type") && l["type"].is_string() ? l["type"].get<std::string>() : "";
    const char* expected = prismatic[i] ? "prismatic" : "revolute";
    if (type != expected) {
      throw InputError(where + ": type '" + type + "': this row is " + expected + " " + names);
    }
    kernels::geometry::DhRow& r = rows[i];
    r.alpha = snap_half_pi(number(l, "alpha", where));
    r.a = number(l, "A", where);
    r.d = number(l, "D", where);
    r.prismatic = prismatic[i];
    const double theta = snap_half_pi(number(l, "theta", where));
    if (r.prismatic && theta != 0.0) {
      throw InputError(where + ": a prismatic row with theta " + std::to_string(theta) + " is not supported (0 only)");
    }
    r.offset = r.prismatic ? number(l, "offset", where) : snap_half_pi(number(l, "offset", where)) + theta;
    r.q_min = number(l, "qmin", where);
    r.q_max = number(l, "qmax", where);
    if (!(r.q_min < r.q_max)) {
      throw InputError(where + ": qmin must be below qmax");
    }
  }
}

}  // namespace

DvrkArmFile read_dvrk_psm_kinematics(const std::string& path) {
  const json doc = parse_json_object(read_text_file(path), path, "dVRK PSM kinematics", "an object with \"DH\"");
  DvrkArmFile a;
  a.name = std::filesystem::path(path).stem().string();
  read_dh_rows(doc, path, "the arm's modified-DH rows", "(outer yaw, outer pitch, insertion)", {false, false, true},
               a.rows);
  return a;
}

DvrkToolFile read_dvrk_tool(const std::string& path) {
  const std::string text = read_text_file(path);
  json doc = parse_json_object(text, path, "dVRK tool", "an object with \"DH\", \"coupling\", ...");
  DvrkToolFile t;
  t.name = std::filesystem::path(path).stem().string();
  read_dh_rows(doc, path, "the tool's modified-DH rows", "(roll, wrist pitch, wrist yaw)", {false, false, false},
               t.rows);
  const auto jaw = doc.find("jaw");
  if (jaw == doc.end() || !jaw->is_object()) {
    throw InputError(path + ": \"jaw\" is missing (its qmin and qmax)");
  }
  t.jaw_min = number(*jaw, "qmin", path + ": \"jaw\"");
  t.jaw_max = number(*jaw, "qmax", path + ": \"jaw\"");
  if (!doc.contains("tooltip-offset")) {
    throw InputError(path + ": \"tooltip-offset\" is missing (4x4)");
  }
  t.tooltip_offset = matrix4(doc["tooltip-offset"], path + ": \"tooltip-offset\"");
  const Eigen::Matrix3d R = t.tooltip_offset.topLeftCorner<3, 3>();
  if ((R * R.transpose() - Eigen::Matrix3d::Identity()).norm() > 1e-6 || std::abs(R.determinant() - 1.0) > 1e-6 ||
      t.tooltip_offset.row(3) != Eigen::RowVector4d(0, 0, 0, 1)) {
    throw InputError(path + ": \"tooltip-offset\" is not a rigid transform (its rotation must be orthonormal)");
  }
  const auto coupling = doc.find("coupling");
  if (coupling == doc.end() || !coupling->is_object() || !coupling->contains("ActuatorToJointPosition")) {
    throw InputError(path + ": \"coupling\": \"ActuatorToJointPosition\" is missing (4x4, discs to joints)");
  }
  t.actuator_to_joint =
      matrix4((*coupling)["ActuatorToJointPosition"], path + ": \"coupling\": \"ActuatorToJointPosition\"");
  if (std::abs(t.actuator_to_joint.determinant()) < 1e-9) {
    throw InputError(path + ": \"coupling\": \"ActuatorToJointPosition\" is singular");
  }
  if (doc.contains("tool-engage-position")) {
    const json& engage = doc.at("tool-engage-position");
    if (!engage.is_object() || !engage.contains("lower") || !engage.contains("upper")) {
      throw InputError(path + ": \"tool-engage-position\" needs \"lower\" and \"upper\"");
    }
    t.engage_lower = vector4(engage.at("lower"), path + ": \"tool-engage-position\": \"lower\"");
    t.engage_upper = vector4(engage.at("upper"), path + ": \"tool-engage-position\": \"upper\"");
    for (std::size_t i = 0; i < 4; ++i) {
      if (t.engage_lower[i] > t.engage_upper[i]) {
        throw InputError(path + ": \"tool-engage-position\": entry " + std::to_string(i + 1) + " has lower " +
                         std::to_string(t.engage_lower[i]) + " above upper " + std::to_string(t.engage_upper[i]));
      }
    }
    t.has_engage = true;
  }
  return t;
}

}  // namespace ts::io
