// The text of an errno value, thread-safe and without allocation: strerror_r into a buffer the
// value holds, so it can be used on any thread (the real-time ones included) and in a Status.
// std::strerror may share one buffer between threads on some C libraries (glibc before 2.32).
#pragma once

#include <cstring>

namespace ts {

class ErrnoText {
 public:
  explicit ErrnoText(int error) noexcept {
    const char* text = pick(strerror_r(error, buf_, sizeof buf_));
    if (text != buf_) {  // the GNU variant may return a static string instead of filling buf_
      std::strncpy(buf_, text, sizeof buf_ - 1);
      buf_[sizeof buf_ - 1] = '\0';
    }
  }
  [[nodiscard]] const char* c_str() const noexcept { return buf_; }

 private:
  // GNU strerror_r returns the text; the XSI one returns 0 or an error and fills buf_.
  const char* pick(const char* gnu) const noexcept { return gnu; }
  const char* pick(int xsi) const noexcept { return xsi == 0 ? buf_ : "unknown error"; }
  char buf_[128] = {};
};

/// ErrnoText(error); `... + ts::errno_text(e).c_str()` is valid to the end of the expression.
[[nodiscard]] inline ErrnoText errno_text(int error) noexcept { return ErrnoText(error); }

}  // namespace ts
