// Runtime SIMD dispatch shared by every kernel (Google Highway, HWY_DYNAMIC_DISPATCH).
//
// Each kernel is compiled for several x86 targets (SSSE3/SSE4, AVX2, AVX-512, plus the portable
// baseline) and the best one the CPU supports is chosen at the first call. Two switches exist:
//  - the reference switch: every public kernel entry calls its scalar `*_ref` implementation
//    instead (force_reference(true), or the environment variable TS_KERNELS=reference at start-up);
//  - ScopedTarget: restricts dispatch to one compiled target, so tests exercise every path.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace ts::kernels {

/// A compiled-and-supported SIMD target (Highway's bit value and its name, e.g. "AVX3").
struct SimdTarget {
  std::int64_t id;
  std::string name;
};

/// Targets compiled into this build that this CPU can run, best first.
[[nodiscard]] std::vector<SimdTarget> simd_targets();
/// The target the next kernel call dispatches to, or "reference" when the reference is forced.
[[nodiscard]] std::string active_target();

/// Routes every public kernel entry to its scalar reference implementation (thread-safe switch).
void force_reference(bool on) noexcept;
[[nodiscard]] bool reference_forced() noexcept;

/// Restricts dynamic dispatch to `target` (one of simd_targets()) for its lifetime. Not
/// thread-safe with concurrent kernel calls: for tests and benchmarks.
class ScopedTarget {
 public:
  explicit ScopedTarget(std::int64_t target);
  ~ScopedTarget();
  ScopedTarget(const ScopedTarget&) = delete;
  ScopedTarget& operator=(const ScopedTarget&) = delete;
};

}  // namespace ts::kernels
