// The dVRK joint PID (PID:mtsPID.cpp, ../shared/research/dvrk_protocol.md section 7), per joint:
//   e  = setpoint_p - measured_p            (tracking error fault when |e| > tolerance)
//   ev = setpoint_v - measured_v            (setpoint_v = 0 when none is given)
//   ei = forget * ei + e, clamped to +-i_limit
//   u  = Kp e + Kd ev + Ki ei, clamped to +-max_effort
// Units: rad / Nm for revolute joints, m / N for prismatic. No allocation; step() is real-time safe.
#pragma once

#include <array>
#include <cstddef>

#include "ts/core/status.hpp"

namespace ts::control {

struct PidGains {
  double kp = 0.0, kd = 0.0, ki = 0.0;
  double tolerance = 0.0;   ///< tracking-error limit (0: unchecked)
  double max_effort = 0.0;  ///< output clamp (0: unclamped)
  double i_limit = 1e9;
  double forget = 1.0;
};

/// The Classic PSM gains (sawControllersPID-PSM.json; index yaw, pitch, insertion, discs 1-4) with
/// the effort limits implied by the IO configuration's maximum currents.
[[nodiscard]] std::array<PidGains, 7> classic_psm_gains() noexcept;

template <std::size_t N>
class JointPid {
 public:
  explicit JointPid(const std::array<PidGains, N>& gains) : gains_(gains) {}

  /// Efforts for one cycle. setpoint_v may be null. deactivate on a tracking error (efforts zeroed)
  /// or a non-finite input; the integrators are kept unchanged on failure.
  [[nodiscard]] Status step(const std::array<double, N>& setpoint_p, const std::array<double, N>* setpoint_v,
                            const std::array<double, N>& measured_p, const std::array<double, N>& measured_v,
                            std::array<double, N>& effort) noexcept;
  void reset() noexcept { ei_.fill(0.0); }
  [[nodiscard]] const std::array<double, N>& error() const noexcept { return e_; }

 private:
  std::array<PidGains, N> gains_;
  std::array<double, N> ei_{};
  std::array<double, N> e_{};
};

}  // namespace ts::control
