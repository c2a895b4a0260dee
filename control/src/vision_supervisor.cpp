#include "ts/control/vision_supervisor.hpp"

#include <algorithm>

namespace ts::control {

const char* to_string(VisionMode m) noexcept {
  switch (m) {
    case VisionMode::tracking:
      return "tracking";
    case VisionMode::holding:
      return "holding";
    case VisionMode::retracting:
      return "retracting";
  }
  return "unknown";
}

Pose VisionSupervisor::update(std::int64_t now_ns, bool marker_seen, bool tissue_ok, const Pose& servo_goal) noexcept {
  if (!started_) {
    started_ = true;
    last_marker_ns_ = now_ns;
    safe_ = servo_goal;
  }
  if (marker_seen) {
    last_marker_ns_ = now_ns;
  }
  if (tissue_ok) {
    tissue_bad_since_ns_ = -1;
  } else if (tissue_bad_since_ns_ < 0) {
    tissue_bad_since_ns_ = now_ns;
  }
  const bool marker_lost = now_ns - last_marker_ns_ > c_.marker_hold_ns;
  const bool tissue_bad = tissue_bad_since_ns_ >= 0;
  if (!marker_lost && !tissue_bad) {
    mode_ = VisionMode::tracking;
    trouble_ns_ = 0;
    safe_ = servo_goal;  // the last goal commanded while everything was good
    return servo_goal;
  }
  trouble_ns_ = now_ns - std::min(marker_lost ? last_marker_ns_ + c_.marker_hold_ns : now_ns,
                                  tissue_bad ? tissue_bad_since_ns_ : now_ns);
  if (tissue_bad && now_ns - tissue_bad_since_ns_ >= c_.tissue_retract_ns) {
    if (mode_ != VisionMode::retracting) {
      mode_ = VisionMode::retracting;
      retract_start_ns_ = now_ns;
    }
    const double travelled =
        std::min(c_.retract_distance_m, c_.retract_speed_mps * static_cast<double>(now_ns - retract_start_ns_) * 1e-9);
    Pose g = safe_;
    g.translation() += safe_.linear() * c_.retract_axis_tip.normalized() * travelled;
    return g;
  }
  if (mode_ == VisionMode::retracting) {
    // Still retracting (the tissue came back but the marker is lost): stay where the retreat got.
    const double travelled =
        std::min(c_.retract_distance_m, c_.retract_speed_mps * static_cast<double>(now_ns - retract_start_ns_) * 1e-9);
    Pose g = safe_;
    g.translation() += safe_.linear() * c_.retract_axis_tip.normalized() * travelled;
    return g;
  }
  mode_ = VisionMode::holding;
  return safe_;
}

}  // namespace ts::control
