// hal::MotionStage: the 3-axis motorised platform that moves the phantom (paper Sec. IV-A).
//
// Frame: the stage frame S, axes x, y, z of the three motors; positions relative to the position at
// activate() (the home), in metres; velocities in m/s. Backends: hal/mock (simulated CiA 402
// drives) and hal/canopen (real drives over SocketCAN).
// Real-time contract as for ArmIO: command()/read() never block beyond one stage period, never
// throw, return Status (error = this cycle failed; deactivate = drive fault, the stage stopped).
#pragma once

#include <array>
#include <cstdint>

#include "ts/core/pose.hpp"
#include "ts/core/status.hpp"
#include "ts/hal/lifecycle.hpp"

namespace ts::hal {

/// Fault bits per axis.
namespace stage_fault {
inline constexpr std::uint32_t kDriveFault = 1u << 0;      ///< the drive reports a fault (CiA 402 Fault)
inline constexpr std::uint32_t kFollowingError = 1u << 1;  ///< position error beyond the drive's window
inline constexpr std::uint32_t kLimitSwitch = 1u << 2;
inline constexpr std::uint32_t kCommunication = 1u << 3;  ///< heartbeat or PDO timeout
}  // namespace stage_fault

struct StageState {
  Vec3 position_m = Vec3::Zero();
  Vec3 velocity_mps = Vec3::Zero();
  std::array<bool, 3> enabled{};          ///< drive in Operation Enabled
  std::array<std::uint32_t, 3> faults{};  ///< stage_fault bits per axis
  std::int64_t time_ns = 0;               ///< Clock time of the measurement
};

/// activate() enables the drives and takes the current position as home; deactivate() stops
/// motion and disables the drives.
class MotionStage : public Device {
 public:
  /// Opens the bus, finds and configures the three drives (inactive, drives disabled).
  [[nodiscard]] virtual Status configure() = 0;
  /// Commands a position (metres from home); refused outside active or when non-finite.
  [[nodiscard]] virtual Status command_position(const Vec3& position_m) noexcept = 0;
  [[nodiscard]] virtual Status read(StageState& out) noexcept = 0;
};

}  // namespace ts::hal
