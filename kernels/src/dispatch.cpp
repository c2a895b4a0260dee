#include "ts/kernels/dispatch.hpp"

#include <hwy/targets.h>
#include <atomic>
#include <cstdlib>
#include <cstring>

namespace ts::kernels {
namespace {

bool reference_from_environment() {
  const char* v = std::getenv("TS_KERNELS");
  return v != nullptr && std::strcmp(v, "reference") == 0;
}

std::atomic<bool>& reference_flag() {
  static std::atomic<bool> flag{reference_from_environment()};
  return flag;
}

}  // namespace

std::vector<SimdTarget> simd_targets() {
  std::vector<SimdTarget> out;
  for (const std::int64_t t : hwy::SupportedAndGeneratedTargets()) {
    out.push_back({t, hwy::TargetName(t)});
  }
  return out;
}

std::string active_target() {
  if (reference_forced()) {
    return "reference";
  }
  const std::int64_t supported = hwy::SupportedTargets() & HWY_TARGETS;
  // The lowest set bit is the best target (Highway orders targets best-first by bit value).
  const std::int64_t best = supported & -supported;
  return best != 0 ? hwy::TargetName(best) : "none";
}

void force_reference(bool on) noexcept { reference_flag().store(on, std::memory_order_relaxed); }
bool reference_forced() noexcept { return reference_flag().load(std::memory_order_relaxed); }

ScopedTarget::ScopedTarget(std::int64_t target) { hwy::SetSupportedTargetsForTest(target); }
ScopedTarget::~ScopedTarget() { hwy::SetSupportedTargetsForTest(0); }

}  // namespace ts::kernels
