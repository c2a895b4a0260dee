// refine_disparity: sub-pixel disparity by aligning the pair around a point.
#include <catch2/catch.hpp>
#include <cmath>
#include <random>
#include <vector>

#include "ts/core/image.hpp"
#include "ts/kernels/stereo/disparity_refine.hpp"

using ts::Image;
using ts::kernels::stereo::DisparityRefineParams;
using ts::kernels::stereo::refine_disparity;

namespace {

// A band-limited texture (a sum of plane waves, periods 5-25 px) that can be sampled anywhere.
struct Texture {
  struct Wave {
    double kx, ky, phase, amp;
  };
  std::vector<Wave> waves;
  explicit Texture(unsigned seed) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> period(5.0, 25.0), angle(0.0, 6.283185307179586), amp(4.0, 12.0);
    for (int i = 0; i < 24; ++i) {
      const double k = 6.283185307179586 / period(rng), a = angle(rng);
      waves.push_back({k * std::cos(a), k * std::sin(a), angle(rng), amp(rng)});
    }
  }
  [[nodiscard]] double at(double x, double y) const {
    double s = 128.0;
    for (const auto& w : waves) s += w.amp * std::sin(w.kx * x + w.ky * y + w.phase);
    return s;
  }
};

std::uint8_t grey(double v) { return static_cast<std::uint8_t>(std::lround(std::clamp(v, 0.0, 255.0))); }

// Left image = texture; right image such that right(x - d(x, y), y) = left(x, y), with the affine
// disparity d = dc + a (x - u0) + b (y - v0) (x found from x' by fixed-point iteration).
void render(const Texture& t, double dc, double a, double b, double u0, double v0, Image<std::uint8_t>& l,
            Image<std::uint8_t>& r) {
  for (int y = 0; y < l.height(); ++y) {
    for (int x = 0; x < l.width(); ++x) {
      l.row(y)[x] = grey(t.at(x, y));
      double xs = x + dc;
      for (int k = 0; k < 20; ++k) xs = x + dc + a * (xs - u0) + b * (y - v0);
      r.row(y)[x] = grey(t.at(xs, y));
    }
  }
}

}  // namespace

TEST_CASE("Disparity refinement recovers sub-pixel and slanted disparities", "[kernels][stereo][refine]") {
  Image<std::uint8_t> l(160, 120), r(160, 120);
  const Texture tex(5);
  SECTION("a constant disparity, from the nearest whole pixel") {
    render(tex, 12.37, 0.0, 0.0, 0.0, 0.0, l, r);
    for (const float u : {70.0f, 80.25f, 95.5f}) {
      const auto res = refine_disparity(l.cview(), r.cview(), u, 60.0f, 12.0f);
      REQUIRE(res);
      CHECK(std::abs(res->disparity - 12.37f) < 0.02f);
      CHECK(res->rms < 2.0f);
    }
  }
  SECTION("a slanted surface is matched at the window's centre") {
    const double u0 = 80.5, v0 = 61.25;
    render(tex, 20.6, 0.02, 0.03, u0, v0, l, r);
    const auto res = refine_disparity(l.cview(), r.cview(), static_cast<float>(u0), static_cast<float>(v0), 21.0f);
    REQUIRE(res);
    CHECK(std::abs(res->disparity - 20.6f) < 0.03f);
  }
  SECTION("starts half a pixel off either way converge to the same value") {
    render(tex, 8.8, 0.0, 0.0, 0.0, 0.0, l, r);
    const auto a = refine_disparity(l.cview(), r.cview(), 90.0f, 50.0f, 8.3f);
    const auto b = refine_disparity(l.cview(), r.cview(), 90.0f, 50.0f, 9.3f);
    REQUIRE(a);
    REQUIRE(b);
    CHECK(std::abs(a->disparity - b->disparity) < 0.005f);
  }
}

TEST_CASE("Disparity refinement refuses what it cannot align", "[kernels][stereo][refine]") {
  Image<std::uint8_t> l(160, 120), r(160, 120);
  const Texture tex(9);
  render(tex, 10.4, 0.0, 0.0, 0.0, 0.0, l, r);
  SECTION("a start beyond max_change_px from the match") {
    DisparityRefineParams p;
    p.max_change_px = 1.0f;
    CHECK_FALSE(refine_disparity(l.cview(), r.cview(), 80.0f, 60.0f, 13.5f, p));
  }
  SECTION("windows leaving either image") {
    CHECK_FALSE(refine_disparity(l.cview(), r.cview(), 5.0f, 60.0f, 10.0f));    // left window
    CHECK_FALSE(refine_disparity(l.cview(), r.cview(), 16.0f, 60.0f, 10.0f));   // its match at x - d
    CHECK_FALSE(refine_disparity(l.cview(), r.cview(), 80.0f, 115.0f, 10.0f));  // bottom rows
  }
  SECTION("no texture along the epipolar line") {
    Image<std::uint8_t> flat_l(160, 120), flat_r(160, 120);
    for (int y = 0; y < 120; ++y) {
      for (int x = 0; x < 160; ++x) {
        flat_l.row(y)[x] = flat_r.row(y)[x] = static_cast<std::uint8_t>(100 + (y % 7));  // rows only
      }
    }
    CHECK_FALSE(refine_disparity(flat_l.cview(), flat_r.cview(), 80.0f, 60.0f, 10.0f));
  }
  SECTION("a right image that does not show the same surface") {
    Image<std::uint8_t> other(160, 120);
    const Texture tex2(77);
    for (int y = 0; y < 120; ++y) {
      for (int x = 0; x < 160; ++x) other.row(y)[x] = grey(tex2.at(x, y));
    }
    CHECK_FALSE(refine_disparity(l.cview(), other.cview(), 80.0f, 60.0f, 10.0f));
  }
  SECTION("bad arguments") {
    Image<std::uint8_t> small(100, 120);
    CHECK_FALSE(refine_disparity(l.cview(), small.cview(), 80.0f, 60.0f, 10.0f));
    CHECK_FALSE(refine_disparity(l.cview(), r.cview(), std::nanf(""), 60.0f, 10.0f));
    DisparityRefineParams p;
    p.half_window = 0;
    CHECK_FALSE(refine_disparity(l.cview(), r.cview(), 80.0f, 60.0f, 10.0f, p));
  }
}
