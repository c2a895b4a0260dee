// CLOCK_MONOTONIC in nanoseconds: the one reading of the system's monotonic clock every layer uses
// (hal::RealClock, the executive's real-time loop, the board protocol's timeouts).
#pragma once

#include <cstdint>
#include <ctime>

namespace ts {

[[nodiscard]] inline std::int64_t monotonic_ns() noexcept {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

}  // namespace ts
