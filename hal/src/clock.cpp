#include "ts/hal/clock.hpp"

#include <cerrno>
#include <ctime>

#include "ts/core/monotonic.hpp"

namespace ts::hal {

std::int64_t RealClock::now_ns() const noexcept { return monotonic_ns(); }

void RealClock::sleep_until_ns(std::int64_t deadline_ns) noexcept {
  timespec ts{};
  ts.tv_sec = static_cast<time_t>(deadline_ns / 1'000'000'000);
  ts.tv_nsec = static_cast<long>(deadline_ns % 1'000'000'000);
  while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) == EINTR) {
  }
}

void VirtualClock::sleep_until_ns(std::int64_t deadline_ns) noexcept {
  std::int64_t cur = now_.load(std::memory_order_relaxed);
  while (deadline_ns > cur && !now_.compare_exchange_weak(cur, deadline_ns, std::memory_order_acq_rel)) {
  }
}

std::int64_t VirtualClock::advance_ns(std::int64_t dt_ns) noexcept {
  if (dt_ns <= 0) {
    return now_ns();
  }
  return now_.fetch_add(dt_ns, std::memory_order_acq_rel) + dt_ns;
}

}  // namespace ts::hal
