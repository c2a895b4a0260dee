// A transparent plant for board-level tests: sensors are set by the test, drives are recorded,
// and the measured current equals the driven current unless a test overrides it.
#pragma once

#include <array>
#include <map>
#include <utility>

#include "ts/firmware_bridge/plant.hpp"

namespace ts::test {

class FakePlant final : public fw::Plant {
 public:
  void drive(std::uint8_t board, int axis, const fw::MotorDrive& d) noexcept override { drives_[{board, axis}] = d; }
  void advance(std::int64_t dt_ns) noexcept override { advanced_ns += dt_ns; }
  [[nodiscard]] fw::MotorSense sense(std::uint8_t board, int axis) const noexcept override {
    fw::MotorSense s;
    const auto it = sensors_.find({board, axis});
    if (it != sensors_.end()) {
      s = it->second;
    }
    if (!current_override) {
      s.current_A = last_drive(board, axis).current_A;
    }
    return s;
  }
  [[nodiscard]] fw::MotorDrive last_drive(std::uint8_t board, int axis) const noexcept {
    const auto it = drives_.find({board, axis});
    return it == drives_.end() ? fw::MotorDrive{} : it->second;
  }
  void set(std::uint8_t board, int axis, const fw::MotorSense& s) { sensors_[{board, axis}] = s; }

  bool current_override = false;
  std::int64_t advanced_ns = 0;

 private:
  std::map<std::pair<int, int>, fw::MotorDrive> drives_;
  std::map<std::pair<int, int>, fw::MotorSense> sensors_;
};

}  // namespace ts::test
