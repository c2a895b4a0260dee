// What the arm does when vision fails (the arm issue's "loss of vision"): the probe's goal comes
// from visual servoing while the marker and the tissue track are good; it holds the last safe goal
// when the marker has not been seen for `marker_hold_ns` or the tissue track is lost or degraded,
// and retracts along the probe axis when the tissue track stays bad for `tissue_retract_ns` while
// holding. Tracking resumes when both are good again (the servo's velocity limits smooth the
// return). Times are Clock ns; no allocation.
#pragma once

#include <cstdint>

#include "ts/core/pose.hpp"
#include "ts/core/rates.hpp"

namespace ts::control {

enum class VisionMode : std::uint8_t { tracking, holding, retracting };
[[nodiscard]] const char* to_string(VisionMode m) noexcept;

struct VisionSupervisorConfig {
  std::int64_t marker_hold_ns = rates::kMarkerLostHold_ns;
  std::int64_t tissue_retract_ns = rates::kTissueLostRetract_ns;
  double retract_speed_mps = 0.005;
  double retract_distance_m = 0.010;
  Vec3 retract_axis_tip = -Vec3::UnitZ();  ///< unit, in the tip frame: away from the tissue
};

class VisionSupervisor {
 public:
  explicit VisionSupervisor(const VisionSupervisorConfig& config = {}) : c_(config) {}

  /// One cycle: `servo_goal` is what visual servoing asks for (valid only when the marker was seen
  /// recently); returns the goal to command and sets mode().
  [[nodiscard]] Pose update(std::int64_t now_ns, bool marker_seen, bool tissue_ok, const Pose& servo_goal) noexcept;
  [[nodiscard]] VisionMode mode() const noexcept { return mode_; }
  /// How long the current problem has lasted (0 while tracking).
  [[nodiscard]] std::int64_t trouble_ns() const noexcept { return trouble_ns_; }

 private:
  VisionSupervisorConfig c_;
  VisionMode mode_ = VisionMode::tracking;
  bool started_ = false;
  std::int64_t last_marker_ns_ = 0, tissue_bad_since_ns_ = -1, retract_start_ns_ = 0, trouble_ns_ = 0;
  Pose safe_ = Pose::Identity();
};

}  // namespace ts::control
