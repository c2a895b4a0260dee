// Internal to hal/sources: the lifecycle half every source shares (SourceLifecycle), and the
// capture thread of the live devices (CaptureThread: runs `read` in a loop, stamps each item with
// the monotonic clock, and pushes it into a drop-oldest queue; `kGoneAfter` failed reads in a row,
// about 2 s at 25 Hz, mean the device is gone, and the queue is closed).
#pragma once

#include <atomic>
#include <functional>
#include <thread>

#include "ts/core/monotonic.hpp"
#include "ts/hal/sources/stereo_sources.hpp"

namespace ts::hal::sources {

/// activate / deactivate / finalize / state for a source interface `Base` (StereoSource,
/// UltrasoundSource): streaming starts in start() and stops in stop() (idempotent).
template <typename Base>
class SourceLifecycle : public Base {
 public:
  Status activate() override {
    if (const Status s = lifecycle_.can_activate(); !s) return s;
    if (const Status s = start(); !s.is_ok()) return s;
    lifecycle_.commit(LifecycleState::active);
    return Status::ok();
  }
  Status deactivate() noexcept override {
    if (const Status s = lifecycle_.can_deactivate(); !s) return s;
    stop();
    lifecycle_.commit(LifecycleState::inactive);
    return Status::ok();
  }
  void finalize() noexcept override {
    stop();
    lifecycle_.commit(LifecycleState::finalized);
  }
  [[nodiscard]] LifecycleState state() const noexcept override { return lifecycle_.state(); }

 protected:
  virtual Status start() { return Status::ok(); }
  virtual void stop() noexcept {}
  Lifecycle lifecycle_;
};

template <typename Item>
class CaptureThread {
 public:
  static constexpr int kGoneAfter = 50;
  /// read(item) fills everything but the item's `t` and `seq`; false on a failed grab.
  CaptureThread(std::size_t capacity, std::function<bool(Item&)> read) : queue_(capacity), read_(std::move(read)) {}
  ~CaptureThread() { stop(); }
  CaptureThread(const CaptureThread&) = delete;
  CaptureThread& operator=(const CaptureThread&) = delete;

  void start() {
    running_ = true;
    thread_ = std::thread([this] { run(); });
  }
  void stop() noexcept {
    running_ = false;
    if (thread_.joinable()) thread_.join();
  }
  [[nodiscard]] DropOldestQueue<Item>& queue() noexcept { return queue_; }
  [[nodiscard]] const DropOldestQueue<Item>& queue() const noexcept { return queue_; }

 private:
  void run() {
    int failures = 0;
    std::uint64_t seq = 0;
    while (running_) {
      Item item;
      if (!read_(item)) {
        if (++failures >= kGoneAfter) break;
        continue;
      }
      failures = 0;
      item.t = monotonic_ns();
      item.seq = seq++;
      queue_.push(std::move(item));
    }
    queue_.close();
  }

  DropOldestQueue<Item> queue_;
  std::function<bool(Item&)> read_;
  std::atomic<bool> running_{false};
  std::thread thread_;
};

}  // namespace ts::hal::sources
