// The fixed-rate control executive: rate groups (servo 1.5 kHz, probe 25 Hz, tissue 10 Hz from
// ts/core/rates.hpp) released at absolute deadlines (next += period), with per-loop statistics in
// constant memory. A missed deadline is counted and skipped, never caught up with a burst.
//
// Two drivers run the same groups:
//   run_virtual()  deterministic stepping on a hal::VirtualClock: releases in deadline order (ties
//                  in the order the groups were added), time advanced to each deadline; the same
//                  inputs give the same sequence of calls.
//   run_realtime() one thread per group on CLOCK_MONOTONIC; each asks for SCHED_FIFO at its
//                  group's priority, memory is locked and the fastest group is pinned to the last
//                  CPU; what was refused is reported (the loops run anyway). Waiting is a hybrid:
//                  clock_nanosleep to `spin_ns` before the deadline, then a spin.
// A step is called with its release deadline (ns on the clock). Steps must not allocate, lock or
// log on the servo path; the executive itself does none of these after start.
#pragma once

#include <array>
#include <atomic>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "ts/core/rates.hpp"
#include "ts/hal/clock.hpp"

namespace ts::control {

/// Durations (ns) in a fixed histogram: 1 us bins up to 10 ms, one overflow bin; no allocation.
class DurationHistogram {
 public:
  static constexpr int kBins = 10'000;  ///< 1 us each
  void add(std::int64_t ns) noexcept;
  /// The q-quantile (0..1) in ns, to the bin's upper edge; the exact maximum for q = 1.
  [[nodiscard]] std::int64_t percentile(double q) const noexcept;
  [[nodiscard]] std::int64_t max() const noexcept { return max_; }
  [[nodiscard]] std::uint64_t count() const noexcept { return count_; }
  void reset() noexcept;

 private:
  std::array<std::uint32_t, kBins + 1> bins_{};
  std::uint64_t count_ = 0;
  std::int64_t max_ = 0;
};

struct LoopStats {
  std::uint64_t cycles = 0;
  std::uint64_t missed = 0;  ///< periods skipped because a cycle started too late
  /// Most consecutive catch-up cycles (released for a deadline that had passed when the previous
  /// cycle finished). Skipping keeps it 0; 1 would mean one cycle ran to catch up.
  int max_burst = 0;
  DurationHistogram jitter;  ///< wake-up time minus the absolute deadline
  DurationHistogram exec;    ///< one cycle's work
  DurationHistogram period;  ///< between consecutive wake-ups
};

/// Latest-value mailbox between two rates: one writer, one reader, lock-free (seqlock). T must be
/// trivially copyable. read() returns false when nothing new was published since the last read.
template <typename T>
class Mailbox {
 public:
  void publish(const T& value) noexcept {
    const std::uint64_t s = seq_.load(std::memory_order_relaxed);
    seq_.store(s + 1, std::memory_order_relaxed);  // odd: writing
    std::atomic_thread_fence(std::memory_order_release);
    value_ = value;
    seq_.store(s + 2, std::memory_order_release);
  }
  [[nodiscard]] bool read(T& out) noexcept {
    for (;;) {
      const std::uint64_t s0 = seq_.load(std::memory_order_acquire);
      if ((s0 & 1) != 0) {
        continue;
      }
      T copy = value_;
      std::atomic_thread_fence(std::memory_order_acquire);
      if (seq_.load(std::memory_order_relaxed) == s0) {
        if (s0 == seen_) {
          return false;
        }
        seen_ = s0;
        out = copy;
        return true;
      }
    }
  }

 private:
  std::atomic<std::uint64_t> seq_{0};
  T value_{};
  std::uint64_t seen_ = 0;  ///< reader side
};

struct RealtimeOptions {
  std::int64_t spin_ns = 50'000;  ///< spin this long before each deadline
  bool lock_memory = true;
  bool pin_fastest = true;
};

/// What the real-time driver obtained, in words for the operator.
struct RealtimeReport {
  std::vector<std::string> notes;  ///< one line per refusal or setting ("SCHED_FIFO 80 refused: ...")
  bool fifo = false;
  bool memory_locked = false;
  bool pinned = false;
};

class Executive {
 public:
  using Step = std::function<void(std::int64_t deadline_ns)>;

  /// Adds a group; before running only. Returns its index.
  std::size_t add(const rates::RateGroup& group, Step step);
  [[nodiscard]] std::size_t size() const noexcept { return groups_.size(); }
  [[nodiscard]] const rates::RateGroup& group(std::size_t i) const { return groups_.at(i).group; }
  [[nodiscard]] const LoopStats& stats(std::size_t i) const { return groups_.at(i).stats; }

  /// Steps every group on `clock` from now for `duration_ns`; first releases one period in.
  void run_virtual(hal::VirtualClock& clock, std::int64_t duration_ns);
  /// Runs every group on its own thread for `duration_ns` (or until stop()).
  RealtimeReport run_realtime(std::int64_t duration_ns, const RealtimeOptions& options = {});
  /// Asks a running run_realtime() to return (from a signal handler too).
  void stop() noexcept { stop_.store(true, std::memory_order_relaxed); }

 private:
  struct Group {
    rates::RateGroup group;
    Step step;
    LoopStats stats;
  };
  void run_group(Group& g, std::int64_t start_ns, std::int64_t end_ns, std::int64_t spin_ns);

  std::vector<Group> groups_;
  std::atomic<bool> stop_{false};
};

}  // namespace ts::control
