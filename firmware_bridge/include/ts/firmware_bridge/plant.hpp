// The plant behind the boards: what the QLA amplifiers drive and what its sensors read, in
// physical units. Declared here, below hal, so that the board model and the board emulator can
// drive it; implemented by the bench world in hal/mock (the apps connect the two).
//
// Indexing: the board id (rotary switch, 0..15) and the axis 0..3 on that board.
// Threading: one thread drives a plant (the board emulator's loop, or the in-process mock).
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>

namespace ts::fw {

/// What one amplifier channel drives this instant.
struct MotorDrive {
  bool amp_on = false;     ///< amplifier enabled and not faulted
  double current_A = 0.0;  ///< commanded motor current (0 when the amplifier is off)
};

/// What one channel's sensors read this instant.
struct MotorSense {
  std::int64_t encoder_counts = 0;    ///< quadrature counts since the plant started (incremental)
  double encoder_velocity_cps = 0.0;  ///< counts per second
  double pot_V = 0.0;                 ///< potentiometer voltage, 0..4.5 V
  double current_A = 0.0;             ///< measured motor current
};

class Plant {
 public:
  virtual ~Plant() = default;
  /// Sets the drive of one channel; held until changed.
  virtual void drive(std::uint8_t board_id, int axis, const MotorDrive& d) noexcept = 0;
  /// Advances the plant's physics by dt_ns (> 0).
  virtual void advance(std::int64_t dt_ns) noexcept = 0;
  [[nodiscard]] virtual MotorSense sense(std::uint8_t board_id, int axis) const noexcept = 0;
  /// Home/limit switches and the clutch/tool/adapter bits as the board's digital-input register
  /// would show them (QLA layout: bits 11-8 negative limits, 7-4 positive limits, 3-0 home).
  [[nodiscard]] virtual std::uint32_t digital_inputs(std::uint8_t board_id) const noexcept {
    (void)board_id;
    return 0;
  }
  /// Simulation only (the board emulator's side channel, port.hpp): the plant's ground truth as
  /// doubles, in the plant's own layout; returns how many were written (0 = none offered).
  [[nodiscard]] virtual std::size_t sim_truth(std::span<double> out) const noexcept {
    (void)out;
    return 0;
  }
  /// Simulation only: puts the plant where `values` says (the plant's own layout); false if it
  /// cannot.
  [[nodiscard]] virtual bool sim_place(std::span<const double> values) noexcept {
    (void)values;
    return false;
  }
};

}  // namespace ts::fw
