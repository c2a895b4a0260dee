// Modified Denavit-Hartenberg (Craig) link transforms, the cisst convention the dVRK uses
// (robModifiedDH): T_i = Rx(alpha) Tx(a) Rz(theta) Tz(d), with theta += offset + q for a revolute
// joint and d += offset + q for a prismatic one. Units: radians and metres.
//
// One implementation for the controller's kinematics (control/psm_kinematics, nominal model) and
// the bench world's true arm (hal/mock/psm_plant, the same chain with seeded model errors), so the
// two differ by their parameters only.
#pragma once

#include <Eigen/Dense>

#include <cmath>
#include <cstddef>

namespace ts::kernels::geometry {

struct DhRow {
  double alpha = 0.0, a = 0.0, d = 0.0, offset = 0.0;
  bool prismatic = false;
  double q_min = 0.0, q_max = 0.0;
};

/// The link transform of `row` at joint position q.
[[nodiscard]] inline Eigen::Matrix4d dh_transform(const DhRow& row, double q) noexcept {
  const double theta = row.prismatic ? 0.0 : row.offset + q;
  const double d = row.prismatic ? row.d + row.offset + q : row.d;
  const double ca = std::cos(row.alpha), sa = std::sin(row.alpha), ct = std::cos(theta), st = std::sin(theta);
  Eigen::Matrix4d T;
  T << ct, -st, 0.0, row.a,            //
      st * ca, ct * ca, -sa, -sa * d,  //
      st * sa, ct * sa, ca, ca * d,    //
      0.0, 0.0, 0.0, 1.0;
  return T;
}

/// The product of the first n link transforms.
[[nodiscard]] inline Eigen::Matrix4d dh_chain(const DhRow* rows, const double* q, std::size_t n) noexcept {
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  for (std::size_t i = 0; i < n; ++i) {
    T = T * dh_transform(rows[i], q[i]);
  }
  return T;
}

}  // namespace ts::kernels::geometry
