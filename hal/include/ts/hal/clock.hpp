// Monotonic time for every loop: real (CLOCK_MONOTONIC) on the robot, virtual in simulation.
// Times are nanoseconds since an arbitrary epoch fixed for the clock's lifetime (never wall time).
#pragma once

#include <atomic>
#include <cstdint>

namespace ts::hal {

class Clock {
 public:
  virtual ~Clock() = default;
  /// Current time in ns; non-decreasing; thread-safe.
  [[nodiscard]] virtual std::int64_t now_ns() const noexcept = 0;
  /// Blocks until now_ns() >= deadline_ns (returns at once if it already is). On the virtual clock
  /// this advances time to the deadline instead of waiting.
  virtual void sleep_until_ns(std::int64_t deadline_ns) noexcept = 0;
};

/// CLOCK_MONOTONIC. sleep_until_ns uses clock_nanosleep(TIMER_ABSTIME), retrying on EINTR.
class RealClock final : public Clock {
 public:
  [[nodiscard]] std::int64_t now_ns() const noexcept override;
  void sleep_until_ns(std::int64_t deadline_ns) noexcept override;
};

/// Deterministic simulated time, moved only by the simulation driver (step/advance/sleep_until).
/// Reads are lock-free and safe from any thread; only one thread should move it.
class VirtualClock final : public Clock {
 public:
  explicit VirtualClock(std::int64_t start_ns = 0) noexcept : now_(start_ns) {}
  [[nodiscard]] std::int64_t now_ns() const noexcept override { return now_.load(std::memory_order_acquire); }
  /// Advances to deadline_ns if it is in the future; never moves time backwards.
  void sleep_until_ns(std::int64_t deadline_ns) noexcept override;
  /// Moves time forward by dt_ns (>= 0; negative values are ignored) and returns the new time.
  std::int64_t advance_ns(std::int64_t dt_ns) noexcept;

 private:
  std::atomic<std::int64_t> now_;
};

}  // namespace ts::hal
