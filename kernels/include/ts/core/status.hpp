// The result of one real-time step (a HAL read/write, a controller cycle).
//
// Three outcomes, as in ros2_control's return_type:
//   ok          the step did what was asked;
//   error       it failed; the caller decides (retry, extrapolate a few cycles, fault);
//   deactivate  the device or controller asks to leave the active state: the executive cancels
//               motion, turns the amplifiers off and reports `reason`.
// Status never allocates and never throws: its reason is copied into a fixed inline buffer
// (truncated to kReasonCapacity - 1 characters), so it can be built and returned on the servo
// thread. Exceptions are for configuration and start-up only and stop at the HAL boundary.
#pragma once

#include <cstdarg>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <string_view>

namespace ts {

enum class StatusCode : std::uint8_t { ok = 0, error = 1, deactivate = 2 };

[[nodiscard]] constexpr std::string_view to_string(StatusCode c) noexcept {
  switch (c) {
    case StatusCode::ok:
      return "ok";
    case StatusCode::error:
      return "error";
    case StatusCode::deactivate:
      return "deactivate";
  }
  return "unknown";
}

class [[nodiscard]] Status {
 public:
  static constexpr std::size_t kReasonCapacity = 192;

  constexpr Status() noexcept = default;
  [[nodiscard]] static constexpr Status ok() noexcept { return Status{}; }
  /// printf-style reason; formatted into the inline buffer (no allocation).
  [[nodiscard]] static Status error(const char* fmt, ...) noexcept __attribute__((format(printf, 1, 2))) {
    va_list ap;
    va_start(ap, fmt);
    Status s(StatusCode::error, fmt, ap);
    va_end(ap);
    return s;
  }
  [[nodiscard]] static Status deactivate(const char* fmt, ...) noexcept __attribute__((format(printf, 1, 2))) {
    va_list ap;
    va_start(ap, fmt);
    Status s(StatusCode::deactivate, fmt, ap);
    va_end(ap);
    return s;
  }

  [[nodiscard]] constexpr StatusCode code() const noexcept { return code_; }
  [[nodiscard]] constexpr bool is_ok() const noexcept { return code_ == StatusCode::ok; }
  [[nodiscard]] constexpr explicit operator bool() const noexcept { return is_ok(); }
  /// Empty for ok; otherwise what went wrong, naming the device/field/value.
  [[nodiscard]] std::string_view reason() const noexcept { return {reason_, std::strlen(reason_)}; }

  /// Keeps the more severe of two outcomes (deactivate > error > ok); the first reason of that
  /// severity wins. Used to combine per-board results of one cycle.
  void merge(const Status& other) noexcept {
    if (static_cast<int>(other.code_) > static_cast<int>(code_)) {
      *this = other;
    }
  }

 private:
  __attribute__((format(printf, 3, 0))) Status(StatusCode code, const char* fmt, va_list ap) noexcept : code_(code) {
    std::vsnprintf(reason_, kReasonCapacity, fmt, ap);
  }

  StatusCode code_ = StatusCode::ok;
  char reason_[kReasonCapacity] = {};
};

}  // namespace ts
