// The scan's sequence (what a user expects of an autonomous scan): approach above the first plan
// point, descend into contact, run the task, retreat. The sequence only decides the phase and how
// far the probe's contact frame is lifted off the desired one along the surface normal ("lift",
// metres, outward); the visual servo (PbvsController) places the probe there. One update() per
// probe cycle with that cycle's servoing error and whether the ultrasound image shows contact.
//
//   approach  lift = approach_height (8 mm: the endoscope is only 60-70 mm away) until the servoing
//             error is within tolerance (timeout: error)
//   contact   lift falls at descend_speed to 0 (the PbvsParams contact offset then presses the face
//             in); the first ultrasound frame with contact once lift is 0 is the first contact
//             (contact_time_s); the probe then settles into its press: the phase ends settle_time_s
//             later, at the first cycle with contact and the servoing error within the approach
//             tolerance (timeout, from the start of the descent: error)
//   task      lift 0 until task_end_s; task_time_s counts from its start (task_start_s)
//   retreat   lift rises at retreat_speed to retreat_height; then done
// stop(reason) from any phase goes to retreat (Ctrl-C, a fault of the vision side); a fault of the
// arm itself is not the sequence's business (the servo switches the amplifiers off).
#pragma once

#include <string>

#include "ts/core/status.hpp"

namespace ts::control {

enum class ScanPhase { approach, contact, task, retreat, done };
[[nodiscard]] const char* to_string(ScanPhase p) noexcept;

struct ScanSequenceParams {
  double approach_height_m = 0.008;
  double approach_tolerance_m = 0.0008;
  double approach_tolerance_deg = 2.0;
  double approach_timeout_s = 12.0;
  double descend_speed_mps = 0.003;
  double contact_timeout_s = 8.0;  ///< from the start of the descent
  /// From the first contact to the task: the arm lags the descent, and the press was still growing
  /// by 0.3-0.5 mm over the first second (a hold's ultrasound reference taken then, NCC 0.66 -> 0.76
  /// on profile 3 along y, 0.81 -> 0.90 along x).
  double settle_time_s = 1.0;
  double retreat_height_m = 0.012;
  double retreat_speed_mps = 0.010;
};

struct ScanCommand {
  ScanPhase phase = ScanPhase::approach;
  double lift_m = 0.0;
  double task_time_s = 0.0;  ///< seconds into the task (0 before it)
};

class ScanSequence {
 public:
  /// The task ends at task_end_s (scan time); the sequence starts in approach at t = 0.
  explicit ScanSequence(double task_end_s, ScanSequenceParams params = {});

  /// One probe cycle at scan time t_s. Returns error (the reason names the phase and what was not
  /// reached) when a phase times out; the sequence has then switched to retreat.
  [[nodiscard]] Status update(double t_s, double error_mm, double error_deg, bool ultrasound_contact, ScanCommand& out);
  /// Leave for retreat now (from approach, contact or task); `reason` is kept for the report.
  void stop(double t_s, const std::string& reason);

  [[nodiscard]] ScanPhase phase() const noexcept { return phase_; }
  [[nodiscard]] double contact_time_s() const noexcept { return contact_s_; }  ///< -1 before contact
  [[nodiscard]] double task_start_s() const noexcept { return task_s_; }       ///< -1 before the task
  [[nodiscard]] const std::string& stop_reason() const noexcept { return stop_reason_; }

 private:
  void enter(ScanPhase p, double t_s);
  ScanSequenceParams p_;
  double task_end_s_;
  ScanPhase phase_ = ScanPhase::approach;
  double phase_start_s_ = 0.0;
  double lift_m_;
  double last_t_s_ = 0.0;
  double contact_s_ = -1.0, task_s_ = -1.0;
  std::string stop_reason_;
};

}  // namespace ts::control
