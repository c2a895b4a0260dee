// The fixed-rate control executive: rate groups (servo 1.5 kHz, probe 25 Hz, tissue 10 Hz from
// ts/core/rates.hpp) released at absolute deadlines (next += period), with per-loop statistics in
// constant memory. A missed deadline is counted and skipped, never caught up with a burst.
//
// Two drivers run the same groups:
//   run_virtual()  deterministic stepping on a hal::VirtualClock: releases in deadline order (ties
//                  in the order the groups were added), time advanced to each deadline; the same
//                  inputs give the same sequence of calls. Compute takes no virtual time, so a
//                  group's result is handed on by its `deliver` step at release + the group's
//                  latency_ns: the delay a loop's work puts between its input and its output.
//   run_realtime() one thread per group on CLOCK_MONOTONIC; each asks for SCHED_FIFO at its
//                  group's priority, memory is locked and the fastest group is pinned to the last
//                  CPU; what was refused is reported (the loops run anyway). Waiting is a hybrid:
//                  clock_nanosleep to `spin_ns` before the deadline, then a spin.
//                  prepare_realtime() creates and configures those threads ahead of the run
//                  (parked), so that a deadline kept across its start (the boards' watchdog) is
//                  not lost to thread creation. A group's `deliver` runs right after its step:
//                  the work itself is the latency.
// A step is called with its release deadline (ns on the clock). Steps must not allocate, lock or
// log on the servo path; the executive itself does none of these after start.
#pragma once

#include <array>
#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <cstring>
#include <functional>
#include <mutex>
#include <stdexcept>
#include <string>
#include <thread>
#include <type_traits>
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
/// The value is held in relaxed atomic words, so a read racing a write is a retry, never a data race.
template <typename T>
class Mailbox {
  static_assert(std::is_trivially_copyable_v<T>, "Mailbox<T>: T must be trivially copyable");
  static constexpr std::size_t kWords = (sizeof(T) + sizeof(std::uint64_t) - 1) / sizeof(std::uint64_t);

 public:
  void publish(const T& value) noexcept {
    std::array<std::uint64_t, kWords> w{};
    std::memcpy(w.data(), static_cast<const void*>(&value), sizeof(T));
    const std::uint64_t s = seq_.load(std::memory_order_relaxed);
    seq_.store(s + 1, std::memory_order_relaxed);  // odd: writing
    std::atomic_thread_fence(std::memory_order_release);
    for (std::size_t i = 0; i < kWords; ++i) {
      words_[i].store(w[i], std::memory_order_relaxed);
    }
    seq_.store(s + 2, std::memory_order_release);
  }
  [[nodiscard]] bool read(T& out) noexcept {
    for (;;) {
      const std::uint64_t s0 = seq_.load(std::memory_order_acquire);
      if ((s0 & 1) != 0) {
        continue;
      }
      std::array<std::uint64_t, kWords> w{};
      for (std::size_t i = 0; i < kWords; ++i) {
        w[i] = words_[i].load(std::memory_order_relaxed);
      }
      std::atomic_thread_fence(std::memory_order_acquire);
      if (seq_.load(std::memory_order_relaxed) == s0) {
        if (s0 == seen_) {
          return false;
        }
        seen_ = s0;
        std::memcpy(static_cast<void*>(&out), w.data(), sizeof(T));
        return true;
      }
    }
  }

 private:
  std::atomic<std::uint64_t> seq_{0};
  std::array<std::atomic<std::uint64_t>, kWords> words_{};
  std::uint64_t seen_ = 0;  ///< reader side
};

/// Bounded single-producer single-consumer queue, lock-free: the servo loop hands samples to a
/// slower loop without waiting. Capacity fixed at construction (a power of two); push() never
/// blocks and returns false when the queue is full (the sample is dropped and counted).
template <typename T>
class SpscQueue {
 public:
  explicit SpscQueue(std::size_t capacity_pow2) : slots_(capacity_pow2), mask_(capacity_pow2 - 1) {
    if (capacity_pow2 < 2 || (capacity_pow2 & mask_) != 0) {
      throw std::invalid_argument("SpscQueue: the capacity must be a power of two, at least 2");
    }
  }
  bool push(const T& value) noexcept {
    const std::size_t h = head_.load(std::memory_order_relaxed);
    if (h - tail_.load(std::memory_order_acquire) == slots_.size()) {
      dropped_.fetch_add(1, std::memory_order_relaxed);
      return false;
    }
    slots_[h & mask_] = value;
    head_.store(h + 1, std::memory_order_release);
    return true;
  }
  bool pop(T& out) noexcept {
    const std::size_t t = tail_.load(std::memory_order_relaxed);
    if (t == head_.load(std::memory_order_acquire)) {
      return false;
    }
    out = slots_[t & mask_];
    tail_.store(t + 1, std::memory_order_release);
    return true;
  }
  [[nodiscard]] std::uint64_t dropped() const noexcept { return dropped_.load(std::memory_order_relaxed); }

 private:
  std::vector<T> slots_;
  std::size_t mask_;
  alignas(64) std::atomic<std::size_t> head_{0};
  alignas(64) std::atomic<std::size_t> tail_{0};
  std::atomic<std::uint64_t> dropped_{0};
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

/// Locks the process's memory, current and future (mlockall), as run_realtime() does unless told
/// not to; `note` says in words what was obtained or why not. Returns whether it was locked.
bool lock_process_memory(std::string& note);

/// The calling thread at SCHED_FIFO `priority` for the object's lifetime, then back to the policy
/// it had: for work that keeps a real-time deadline before the loops' own threads take over (the
/// arm's start-up feeds the boards' 30 ms watchdog from the main thread). A refusal leaves the
/// thread as it was; note() says in words what was obtained or why not.
class ScopedFifo {
 public:
  explicit ScopedFifo(int priority);
  ~ScopedFifo();
  ScopedFifo(const ScopedFifo&) = delete;
  ScopedFifo& operator=(const ScopedFifo&) = delete;
  [[nodiscard]] bool granted() const noexcept { return granted_; }
  [[nodiscard]] const std::string& note() const noexcept { return note_; }

 private:
  bool granted_ = false;
  int old_policy_ = 0;
  int old_priority_ = 0;
  std::string note_;
};

class Executive {
 public:
  using Step = std::function<void(std::int64_t deadline_ns)>;

  /// Adds a group; before running only. Returns its index. `deliver` (optional) is the part of
  /// the cycle that makes its result visible to the other loops, called with the cycle's release
  /// deadline: in virtual time at release + group.latency_ns (before any release at that time; a
  /// stop or the run's end drops a result not yet due), in real time straight after the step.
  /// Throws std::invalid_argument for a group without a period, a missing step, or, with
  /// `deliver`, a latency outside 0..period (a result must be delivered before the next release).
  std::size_t add(const rates::RateGroup& group, Step step, Step deliver = {});
  [[nodiscard]] std::size_t size() const noexcept { return groups_.size(); }
  [[nodiscard]] const rates::RateGroup& group(std::size_t i) const { return groups_.at(i).group; }
  [[nodiscard]] const LoopStats& stats(std::size_t i) const { return groups_.at(i).stats; }

  /// Steps every group on `clock` from now for `duration_ns` (or until a step calls stop()); first
  /// releases one period in.
  void run_virtual(hal::VirtualClock& clock, std::int64_t duration_ns);
  /// Runs every group on its own thread for `duration_ns` (or until stop()). Threads made by
  /// prepare_realtime() are released (the run starts when they are); the rest are created here.
  RealtimeReport run_realtime(std::int64_t duration_ns, const RealtimeOptions& options = {});
  /// Creates one thread per group of `plan` now, each at its group's scheduling (SCHED_FIFO at its
  /// priority or SCHED_OTHER at its nice value; the fastest pinned if options.pin_fastest), and
  /// parks it; the next run_realtime() releases them. Creating a thread under mlockall populates
  /// its whole stack: 5-7 ms a thread on a quiet 2-core machine, 15 ms under load, which a run
  /// started from a live arm cannot spend (the boards' watchdog is 30 ms). The groups added by
  /// then must be `plan`, in order (std::logic_error otherwise). Parked threads take no CPU; those
  /// never released are released with nothing to run and joined by the destructor. Throws
  /// std::logic_error if threads are parked already, std::system_error if one cannot be created.
  void prepare_realtime(const std::vector<rates::RateGroup>& plan, const RealtimeOptions& options = {});
  [[nodiscard]] std::size_t prepared_threads() const noexcept { return parked_.size(); }

  Executive() = default;
  ~Executive();
  Executive(const Executive&) = delete;
  Executive& operator=(const Executive&) = delete;
  /// Asks a running run (either driver) to return: from a step or a signal handler. In virtual
  /// time no release after the calling step happens; in real time each thread ends after its
  /// current cycle.
  void stop() noexcept { stop_.store(true, std::memory_order_relaxed); }
  [[nodiscard]] bool stop_requested() const noexcept { return stop_.load(std::memory_order_relaxed); }
  /// The clock's reading when the current (or last) run started: a step's time into the run is
  /// its deadline minus this.
  [[nodiscard]] std::int64_t start_ns() const noexcept { return start_ns_.load(std::memory_order_acquire); }

 private:
  struct Group {
    rates::RateGroup group;
    Step step;
    Step deliver;
    LoopStats stats;
  };
  void run_group(Group& g, std::int64_t start_ns, std::int64_t end_ns, std::int64_t spin_ns);
  /// One loop's thread: its scheduling (a note in words), then, once released, its group's run.
  struct ThreadSetup {
    std::string note;
    bool fifo = false;
    bool pinned = false;
  };
  static ThreadSetup configure_thread(const rates::RateGroup& group, bool pin);
  /// Releases the parked threads without running them and joins them.
  void cancel_parked();

  std::vector<Group> groups_;
  // Parked threads (prepare_realtime): their plan, setup and the release.
  std::vector<rates::RateGroup> parked_plan_;
  std::vector<ThreadSetup> parked_setup_;
  std::vector<std::thread> parked_;
  std::mutex park_mu_;
  std::condition_variable park_cv_;
  bool park_released_ = false;
  bool park_run_ = false;
  std::int64_t park_start_ns_ = 0, park_end_ns_ = 0, park_spin_ns_ = 0;
  std::size_t park_ready_ = 0;
  std::atomic<bool> stop_{false};
  std::atomic<std::int64_t> start_ns_{0};
};

}  // namespace ts::control
