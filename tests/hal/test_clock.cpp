#include <atomic>
#include <catch2/catch.hpp>
#include <thread>
#include <vector>

#include "ts/hal/clock.hpp"

using ts::hal::RealClock;
using ts::hal::VirtualClock;

TEST_CASE("VirtualClock steps only when told to", "[hal][clock]") {
  VirtualClock c(1'000);
  CHECK(c.now_ns() == 1'000);
  CHECK(c.now_ns() == 1'000);
  CHECK(c.advance_ns(666'667) == 667'667);
  CHECK(c.now_ns() == 667'667);
  c.advance_ns(-5);  // ignored: time never goes back
  CHECK(c.now_ns() == 667'667);
  c.sleep_until_ns(1'000'000);
  CHECK(c.now_ns() == 1'000'000);
  c.sleep_until_ns(10);  // a deadline in the past returns at once
  CHECK(c.now_ns() == 1'000'000);
}

TEST_CASE("VirtualClock: 1.5 kHz stepping lands on exact absolute deadlines", "[hal][clock]") {
  VirtualClock c;
  const std::int64_t period = 666'667;
  std::int64_t next = 0;
  for (int i = 0; i < 1500; ++i) {
    next += period;
    c.sleep_until_ns(next);
  }
  CHECK(c.now_ns() == 1500 * period);
}

TEST_CASE("VirtualClock reads are monotonic from other threads", "[hal][clock]") {
  VirtualClock c;
  std::atomic<bool> done{false};
  std::atomic<bool> went_back{false};
  std::thread reader([&] {
    std::int64_t last = 0;
    while (!done.load()) {
      const std::int64_t t = c.now_ns();
      if (t < last) {
        went_back = true;
      }
      last = t;
    }
  });
  for (int i = 0; i < 200'000; ++i) {
    c.advance_ns(3);
  }
  done = true;
  reader.join();
  CHECK_FALSE(went_back.load());
  CHECK(c.now_ns() == 600'000);
}

TEST_CASE("RealClock is monotonic and sleeps until an absolute deadline", "[hal][clock]") {
  RealClock c;
  const std::int64_t t0 = c.now_ns();
  CHECK(t0 > 0);
  const std::int64_t deadline = t0 + 2'000'000;
  c.sleep_until_ns(deadline);
  const std::int64_t t1 = c.now_ns();
  CHECK(t1 >= deadline);
  CHECK(t1 - t0 < 2'000'000'000);  // sanity: not stuck
  c.sleep_until_ns(t0);            // past deadline: no wait
  CHECK(c.now_ns() >= t1);
}
