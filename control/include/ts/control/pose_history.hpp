// The servo loop's recent end-effector poses, for pairing them with camera measurements: a
// marker pose belongs to its image's capture time (the camera is ~40 ms late), so the arm pose used
// with it (PBVS, hand-eye collection) is the one the arm had then, not the newest.
//
// One writer (the servo loop, 1.5 kHz) and any number of readers (the probe loop) without locks:
// a ring of kCapacity samples, each slot guarded by its own sequence number (odd while being
// written); a reader that overlaps a write of a slot it reads retries. push() never blocks, never
// allocates. Times are Clock ns (monotonic, increasing).
#pragma once

#include <array>
#include <atomic>
#include <cstdint>
#include <optional>

#include "ts/core/pose.hpp"

namespace ts::control {

class PoseHistory {
 public:
  /// 1024 samples: 0.68 s at the servo rate, well beyond the camera's latency.
  static constexpr std::size_t kCapacity = 1024;

  /// Records B_T_E at t_ns. A time not after the previous one is ignored (returns false).
  bool push(std::int64_t t_ns, const Pose& B_T_E) noexcept;

  /// The pose at t_ns: interpolated between the two samples around it (translation linearly,
  /// rotation by slerp); the newest one when t_ns is after it by at most max_ahead_ns; nullopt when
  /// t_ns is older than the oldest sample kept, further ahead, or the history is empty.
  [[nodiscard]] std::optional<Pose> at(std::int64_t t_ns, std::int64_t max_ahead_ns = 2'000'000) const noexcept;

  /// Time span held: [oldest, newest] (both 0 when empty).
  [[nodiscard]] std::int64_t oldest_ns() const noexcept;
  [[nodiscard]] std::int64_t newest_ns() const noexcept;

 private:
  // The data fields are atomics too (relaxed), so a reader racing the writer reads stale or
  // mixed values (detected by seq) but never has undefined behaviour.
  struct Slot {
    std::atomic<std::uint32_t> seq{0};
    std::atomic<std::int64_t> t_ns{0};
    std::array<std::atomic<double>, 7> q{};  // translation xyz, quaternion xyzw
  };
  struct Sample {
    std::int64_t t_ns;
    Vec3 p;
    Eigen::Quaterniond r;
  };
  [[nodiscard]] bool read(std::uint64_t index, Sample& out) const noexcept;

  std::array<Slot, kCapacity> slots_{};
  std::atomic<std::uint64_t> count_{0};  // samples ever pushed; slot of sample k is k % kCapacity
  std::int64_t last_t_ns_ = 0;           // writer only
};

/// The pose at t_ns extrapolated at constant velocity from two estimates (a at ta_ns, b at tb_ns,
/// ta < tb): b moved on by the fraction (t - tb) / (tb - ta) of the motion a -> b (rotation about
/// the same axis, in the frame the poses are expressed in). The fraction is clamped to
/// [0, max_ratio] so that a stale pair never throws the pose far; b itself when ta >= tb.
/// Used to bring the 10 Hz tissue transform to the time of a newer marker image.
[[nodiscard]] Pose extrapolate(const Pose& a, std::int64_t ta_ns, const Pose& b, std::int64_t tb_ns, std::int64_t t_ns,
                               double max_ratio = 1.5) noexcept;

}  // namespace ts::control
