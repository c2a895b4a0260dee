#include "ts/control/joint_pid.hpp"

#include <algorithm>
#include <cmath>

namespace ts::control {

std::array<PidGains, 7> classic_psm_gains() noexcept {
  // Effort limits: maximum_current / effort_to_current (1.34 A, 0.67 A; 0.404089 A/Nm,
  // 0.067828 A/N, 1.949705 A/Nm).
  const double yaw_pitch = 1.34 / 0.404089, insertion = 0.67 / 0.067828, disc = 0.67 / 1.949705;
  return {{{120.0, 6.0, 0.0, 0.5, yaw_pitch},
           {120.0, 5.0, 0.0, 0.5, yaw_pitch},
           {6000.0, 200.0, 0.0, 0.05, insertion},
           {6.0, 0.09, 0.0, 0.6, disc},
           {6.0, 0.09, 0.0, 0.6, disc},
           {6.0, 0.09, 0.0, 0.6, disc},
           {6.0, 0.09, 0.0, 0.6, disc}}};
}

template <std::size_t N>
Status JointPid<N>::step(const std::array<double, N>& setpoint_p, const std::array<double, N>* setpoint_v,
                         const std::array<double, N>& measured_p, const std::array<double, N>& measured_v,
                         std::array<double, N>& effort) noexcept {
  std::array<double, N> ei = ei_;
  for (std::size_t i = 0; i < N; ++i) {
    const PidGains& g = gains_[i];
    const double sv = setpoint_v != nullptr ? (*setpoint_v)[i] : 0.0;
    if (!std::isfinite(setpoint_p[i]) || !std::isfinite(sv) || !std::isfinite(measured_p[i]) ||
        !std::isfinite(measured_v[i])) {
      effort.fill(0.0);
      return Status::deactivate("joint %zu: non-finite setpoint or measurement", i);
    }
    const double e = setpoint_p[i] - measured_p[i];
    e_[i] = e;
    if (g.tolerance > 0.0 && std::abs(e) > g.tolerance) {
      effort.fill(0.0);
      return Status::deactivate("joint %zu: tracking error %.4f beyond the tolerance %.4f", i, e, g.tolerance);
    }
    ei[i] = std::clamp(g.forget * ei[i] + e, -g.i_limit, g.i_limit);
    double u = g.kp * e + g.kd * (sv - measured_v[i]) + g.ki * ei[i];
    if (g.max_effort > 0.0) {
      u = std::clamp(u, -g.max_effort, g.max_effort);
    }
    effort[i] = u;
  }
  ei_ = ei;
  return Status::ok();
}

template class JointPid<7>;
template class JointPid<1>;

}  // namespace ts::control
