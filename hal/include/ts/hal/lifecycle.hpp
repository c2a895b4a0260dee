// Device lifecycle shared by every HAL interface (ros2_control's managed-node states):
//
//   unconfigured --configure()--> inactive --activate()--> active
//        ^                          |  ^                      |
//        |                          |  +----deactivate()------+
//        +------(failed configure)  +--finalize()--> finalized (terminal; also from any state)
//
//   inactive: the device is opened and checked; reads are allowed, commands are refused.
//   active:   commands are accepted (power, motion).
//   finalized: everything is released and outputs are safe (amplifiers off, motion stopped).
#pragma once

#include <cstdint>
#include <string_view>

#include "ts/core/status.hpp"

namespace ts::hal {

enum class LifecycleState : std::uint8_t { unconfigured, inactive, active, finalized };

[[nodiscard]] std::string_view to_string(LifecycleState s) noexcept;

/// The transition rules in one place; backends hold one and ask it before acting.
class Lifecycle {
 public:
  [[nodiscard]] LifecycleState state() const noexcept { return state_; }
  /// Checks the transition; on success the caller does the work and then calls commit().
  [[nodiscard]] Status can_configure() const noexcept;
  [[nodiscard]] Status can_activate() const noexcept;
  [[nodiscard]] Status can_deactivate() const noexcept;
  /// Reads need inactive or active; commands need active.
  [[nodiscard]] Status can_read() const noexcept;
  [[nodiscard]] Status can_command() const noexcept;
  void commit(LifecycleState next) noexcept { state_ = next; }

 private:
  LifecycleState state_ = LifecycleState::unconfigured;
};

/// The lifecycle half of every device interface (ArmIO, StereoCamera, UltrasoundSource,
/// MotionStage); each adds its own configure() and real-time calls.
class Device {
 public:
  virtual ~Device() = default;
  /// inactive -> active: the device streams / accepts commands.
  [[nodiscard]] virtual Status activate() = 0;
  /// active -> inactive: outputs safe (amplifiers off, motion stopped, streaming stopped).
  [[nodiscard]] virtual Status deactivate() noexcept = 0;
  /// Any state -> finalized: outputs safe, resources released. Idempotent.
  virtual void finalize() noexcept = 0;
  [[nodiscard]] virtual LifecycleState state() const noexcept = 0;
};

}  // namespace ts::hal
