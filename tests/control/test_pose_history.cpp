#include <atomic>
#include <catch2/catch.hpp>
#include <thread>

#include "ts/control/pose_history.hpp"

using namespace ts;
using namespace ts::control;

namespace {
// A known motion: translation linear in time, rotation about a fixed axis at a constant rate.
Pose motion(std::int64_t t_ns) {
  const double t = static_cast<double>(t_ns) * 1e-9;
  return make_pose(Vec3(0.2, 1.0, 0.3), 0.5 * t, Vec3(0.01 * t, -0.02 * t, 0.1 + 0.005 * t));
}
constexpr std::int64_t kPeriod = 666'667;  // 1.5 kHz
}  // namespace

TEST_CASE("PoseHistory: the pose at a capture time is interpolated between servo samples", "[control][history]") {
  PoseHistory h;
  CHECK_FALSE(h.at(0));
  for (int k = 0; k < 3000; ++k) CHECK(h.push(1'000'000'000 + k * kPeriod, motion(1'000'000'000 + k * kPeriod)));
  CHECK_FALSE(h.push(1'000'000'000, motion(0)));  // not after the newest: ignored
  const std::int64_t newest = 1'000'000'000 + 2999 * kPeriod;
  CHECK(h.newest_ns() == newest);
  // 40 ms before the newest (the camera's latency), between two samples.
  const std::int64_t t = newest - 40'000'000 - 123'456;
  const auto p = h.at(t);
  REQUIRE(p);
  const auto e = pose_error(motion(t), *p);
  CHECK(e.translation_m < 1e-12);
  CHECK(e.rotation_rad < 1e-9);
  // Just ahead of the newest: the newest; far ahead or older than the ring: nothing.
  CHECK(h.at(newest + 1'000'000));
  CHECK_FALSE(h.at(newest + 5'000'000));
  CHECK_FALSE(h.at(newest - 700'000'000));
  CHECK(h.oldest_ns() > newest - static_cast<std::int64_t>(PoseHistory::kCapacity) * kPeriod);
}

TEST_CASE("PoseHistory: a reader beside the writer never sees a torn sample", "[control][history]") {
  PoseHistory h;
  std::atomic<bool> stop{false};
  std::atomic<std::int64_t> written{0};
  std::thread writer([&] {
    for (std::int64_t k = 1; k < 200000 && !stop.load(); ++k) {
      h.push(k * kPeriod, motion(k * kPeriod));
      written.store(k * kPeriod, std::memory_order_release);
    }
  });
  int checked = 0;
  while (checked < 20000) {
    const std::int64_t w = written.load(std::memory_order_acquire);
    if (w < 100 * kPeriod) continue;
    const std::int64_t t = w - 40 * kPeriod - kPeriod / 3;
    if (const auto p = h.at(t)) {
      const auto e = pose_error(motion(t), *p);
      REQUIRE(e.translation_m < 1e-9);
      REQUIRE(e.rotation_rad < 1e-6);
      ++checked;
    }
  }
  stop.store(true);
  writer.join();
  CHECK(checked == 20000);
}

TEST_CASE("extrapolate: constant velocity from two poses, clamped", "[control][pose_history]") {
  using ts::control::extrapolate;
  const ts::Pose a = ts::make_pose(ts::Vec3::UnitZ(), ts::deg_to_rad(10.0), ts::Vec3(0.010, 0.0, 0.060));
  // b: 2 mm further along x and 1 degree more about z, 100 ms later.
  const ts::Pose D = ts::make_pose(ts::Vec3::UnitZ(), ts::deg_to_rad(1.0), ts::Vec3(0.002, 0.0, 0.0));
  const ts::Pose b = D * a;
  // 50 ms after b: half of D again.
  const ts::Pose half = ts::make_pose(ts::Vec3::UnitZ(), ts::deg_to_rad(0.5), ts::Vec3(0.001, 0.0, 0.0));
  const auto e = ts::pose_error(half * b, extrapolate(a, 0, b, 100'000'000, 150'000'000));
  CHECK(e.translation_m < 1e-6);
  CHECK(e.rotation_rad < 1e-9);
  // At b's time, or before it: b. Far ahead: clamped at 1.5 x D.
  CHECK(ts::pose_error(b, extrapolate(a, 0, b, 100'000'000, 100'000'000)).translation_m < 1e-12);
  CHECK(ts::pose_error(b, extrapolate(a, 0, b, 100'000'000, 20'000'000)).translation_m < 1e-12);
  const ts::Pose far = extrapolate(a, 0, b, 100'000'000, 10'000'000'000);
  const ts::Pose one_half = ts::make_pose(ts::Vec3::UnitZ(), ts::deg_to_rad(1.5), ts::Vec3(0.003, 0.0, 0.0));
  CHECK(ts::pose_error(one_half * b, far).rotation_rad < 1e-9);
  // Degenerate times: b.
  CHECK(ts::pose_error(b, extrapolate(a, 5, b, 5, 100)).translation_m < 1e-12);
}
