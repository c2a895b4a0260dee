// SplitMix64 (Steele, Lea and Flood, OOPSLA 2014): a small, well-mixed, seedable generator whose
// sequence is the same on every platform and build (unlike the standard distributions), for the
// simulator's and the calibrations' seeded choices.
#pragma once

#include <cstddef>
#include <cstdint>

namespace ts {

class SplitMix64 {
 public:
  explicit constexpr SplitMix64(std::uint64_t state) noexcept : state_(state) {}
  constexpr std::uint64_t next() noexcept {
    std::uint64_t z = (state_ += 0x9E3779B97F4A7C15ULL);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
    return z ^ (z >> 31);
  }
  /// Uniform in [-1, 1), from the top 53 bits.
  constexpr double symmetric() noexcept { return 2.0 * (static_cast<double>(next() >> 11) * 0x1.0p-53) - 1.0; }
  /// Uniform in [0, n) (modulo: a bias of n / 2^64, nothing at the sizes used here).
  constexpr std::size_t below(std::size_t n) noexcept { return static_cast<std::size_t>(next() % n); }

 private:
  std::uint64_t state_;
};

}  // namespace ts
