// The control executive: deterministic virtual stepping, absolute deadlines, skipped (never
// caught up) overruns in real time, the histogram's percentiles and the lock-free mailbox.
#include <catch2/catch.hpp>

#include <pthread.h>

#include <atomic>
#include <cstring>
#include <thread>
#include <vector>

#include "ts/control/executive.hpp"

using namespace ts;

TEST_CASE("Virtual time releases every group at its absolute deadlines, in order", "[control][executive]") {
  control::Executive ex;
  std::vector<std::pair<char, std::int64_t>> calls;
  hal::VirtualClock clock(1'000);
  ex.add(rates::kServo, [&](std::int64_t t) { calls.emplace_back('s', t); });
  ex.add(rates::kProbe, [&](std::int64_t t) {
    calls.emplace_back('p', t);
    CHECK(clock.now_ns() == t);  // the clock stands at the deadline while a step runs
  });
  ex.add(rates::kTissue, [&](std::int64_t t) { calls.emplace_back('t', t); });
  ex.run_virtual(clock, 1'000'000'000);
  CHECK(ex.stats(0).cycles == 1'000'000'000 / rates::kServo.period_ns);  // 1499: the period is 666667 ns
  CHECK(ex.stats(1).cycles == 25);
  CHECK(ex.stats(2).cycles == 10);
  CHECK(clock.now_ns() == 1'000'001'000);
  for (std::size_t i = 1; i < calls.size(); ++i) {
    REQUIRE(calls[i].second >= calls[i - 1].second);
  }
  // Deadlines are start + k period exactly (no drift): the probe's 25th release is at 1 s.
  std::int64_t last_probe = 0;
  int servo = 0;
  for (const auto& [who, t] : calls) {
    if (who == 'p') {
      last_probe = t;
    }
    if (who == 's') {
      ++servo;
      CHECK(t == 1'000 + servo * rates::kServo.period_ns);
    }
  }
  CHECK(last_probe == 1'000 + 25 * rates::kProbe.period_ns);
  // The same run again gives the same sequence.
  control::Executive ex2;
  std::vector<std::pair<char, std::int64_t>> calls2;
  hal::VirtualClock clock2(1'000);
  ex2.add(rates::kServo, [&](std::int64_t t) { calls2.emplace_back('s', t); });
  ex2.add(rates::kProbe, [&](std::int64_t t) { calls2.emplace_back('p', t); });
  ex2.add(rates::kTissue, [&](std::int64_t t) { calls2.emplace_back('t', t); });
  ex2.run_virtual(clock2, 1'000'000'000);
  CHECK(calls2 == calls);
}

TEST_CASE("Virtual time delivers a group's result one latency after its release", "[control][executive]") {
  // A 10 Hz group whose result is due 30 ms after its release, read by a 25 Hz group: the result
  // of the release at t is what every release from t + 30 ms on sees, never one before.
  control::Executive ex;
  hal::VirtualClock clock(0);
  rates::RateGroup slow = rates::kTissue;
  slow.latency_ns = 30'000'000;
  std::int64_t computed = -1, delivered = -1;               // the release whose result is computed / visible
  std::vector<std::pair<std::int64_t, std::int64_t>> seen;  // (reader's release, result it sees)
  std::vector<std::int64_t> deliveries;
  ex.add(rates::kProbe, [&](std::int64_t t) { seen.emplace_back(t, delivered); });
  ex.add(
      slow, [&](std::int64_t t) { computed = t; },
      [&](std::int64_t t) {
        CHECK(t == computed);  // the release of the cycle being delivered
        CHECK(clock.now_ns() == t + slow.latency_ns);
        deliveries.push_back(clock.now_ns());
        delivered = t;
      });
  ex.run_virtual(clock, 1'000'000'000);
  REQUIRE(deliveries.size() == 9);  // the release at 1 s would be due after the run's end: dropped
  CHECK(deliveries.front() == 130'000'000);
  CHECK(ex.stats(1).cycles == 10);
  CHECK(ex.stats(1).exec.count() == 10);  // the undelivered cycle's work counts too
  for (const auto& [t, result] : seen) {
    const std::int64_t expected = t < 130'000'000 ? -1 : ((t - 30'000'000) / 100'000'000) * 100'000'000;
    INFO("reader at " << t);
    CHECK(result == expected);
  }

  // A latency of one period: due at the next release, and delivered before it.
  control::Executive ex2;
  hal::VirtualClock clock2(0);
  rates::RateGroup whole = rates::kTissue;
  whole.latency_ns = whole.period_ns;
  std::vector<char> order;
  ex2.add(
      whole, [&](std::int64_t) { order.push_back('s'); }, [&](std::int64_t) { order.push_back('d'); });
  ex2.run_virtual(clock2, 300'000'000);
  CHECK(order == std::vector<char>{'s', 'd', 's', 'd', 's'});

  // Latency 0: straight after the step. A stop from a step drops its delivery with every release.
  control::Executive ex3;
  hal::VirtualClock clock3(0);
  rates::RateGroup now = rates::kProbe;
  now.latency_ns = 0;
  int steps = 0, delivered3 = 0;
  ex3.add(
      now,
      [&](std::int64_t) {
        if (++steps == 3) {
          ex3.stop();
        }
      },
      [&](std::int64_t t) {
        CHECK(clock3.now_ns() == t);
        ++delivered3;
      });
  ex3.run_virtual(clock3, 1'000'000'000);
  CHECK(steps == 3);
  CHECK(delivered3 == 2);

  // A result cannot be due after the group's next release.
  control::Executive bad;
  rates::RateGroup late = rates::kProbe;
  late.latency_ns = late.period_ns + 1;
  CHECK_THROWS_WITH(bad.add(
                        late, [](std::int64_t) {}, [](std::int64_t) {}),
                    Catch::Contains("delivery latency 40000001 ns is outside 0..40000000 ns"));
  late.latency_ns = -1;
  CHECK_THROWS_AS(bad.add(
                      late, [](std::int64_t) {}, [](std::int64_t) {}),
                  std::invalid_argument);
  CHECK_NOTHROW(bad.add(late, [](std::int64_t) {}));  // no delivery step: the latency is not used
}

TEST_CASE("In real time a group's result is delivered straight after its step", "[control][executive]") {
  control::Executive ex;
  const rates::RateGroup g{
      "test", 500.0, rates::period_from_hz(500.0), 0, rates::period_from_hz(500.0), rates::period_from_hz(500.0)};
  std::int64_t stepped = -1;
  int mismatched = 0, deliveries = 0;
  ex.add(
      g, [&](std::int64_t t) { stepped = t; },
      [&](std::int64_t t) {
        mismatched += t == stepped ? 0 : 1;
        ++deliveries;
      });
  (void)ex.run_realtime(50'000'000);
  CHECK(deliveries == static_cast<int>(ex.stats(0).cycles));
  CHECK(deliveries > 0);
  CHECK(mismatched == 0);
}

TEST_CASE("A real-time overrun is counted and skipped, never caught up with a burst", "[control][executive]") {
  control::Executive ex;
  const rates::RateGroup g{"test", 500.0, rates::period_from_hz(500.0), 0, rates::period_from_hz(500.0), 0};
  int n = 0;
  ex.add(g, [&](std::int64_t) {
    if (++n == 20) {  // one cycle takes 7.5 periods
      std::this_thread::sleep_for(std::chrono::microseconds(15'000));
    }
  });
  const auto report = ex.run_realtime(300'000'000);
  const auto& s = ex.stats(0);
  INFO("cycles " << s.cycles << " missed " << s.missed << " burst " << s.max_burst);
  CHECK(s.missed >= 7);
  CHECK(s.max_burst <= 1);
  CHECK(s.cycles + s.missed <= 151);
  CHECK(s.cycles + s.missed >= 140);
  CHECK(s.exec.max() >= 15'000'000);
  CHECK_FALSE(report.notes.empty());
}

TEST_CASE("Duration histogram percentiles in constant memory", "[control][executive]") {
  control::DurationHistogram h;
  for (int i = 1; i <= 1000; ++i) {
    h.add(i * 1000);  // 1 .. 1000 us
  }
  CHECK(h.count() == 1000);
  CHECK(h.percentile(0.5) == Approx(501'000).margin(1000));
  CHECK(h.percentile(0.99) == Approx(991'000).margin(1000));
  CHECK(h.percentile(1.0) == 1'000'000);
  h.add(50'000'000);  // beyond the last bin: kept exactly as the maximum
  CHECK(h.percentile(1.0) == 50'000'000);
  h.reset();
  CHECK(h.count() == 0);
  CHECK(h.percentile(0.5) == 0);
}

TEST_CASE("The mailbox hands the latest value across threads, whole", "[control][executive]") {
  struct Sample {
    std::int64_t k;
    double a[6];
  };
  control::Mailbox<Sample> box;
  std::atomic<bool> done{false};
  std::thread writer([&] {
    for (std::int64_t k = 1; k <= 200'000; ++k) {
      Sample s{k, {}};
      for (double& v : s.a) {
        v = static_cast<double>(k);
      }
      box.publish(s);
    }
    done = true;
  });
  std::int64_t last = 0;
  int torn = 0, reads = 0;
  Sample s{};
  // Every successful read is counted (however the two threads are scheduled: on a loaded machine
  // the writer may finish before the first read; the final value is still there to be read).
  for (;;) {
    const bool finished = done.load();
    if (box.read(s)) {
      ++reads;
      for (const double v : s.a) {
        torn += v != static_cast<double>(s.k);
      }
      CHECK(s.k > last);  // never an older value, never the same one twice
      last = s.k;
    } else if (finished) {
      break;
    }
  }
  writer.join();
  CHECK(torn == 0);
  CHECK(reads > 0);
  CHECK(last == 200'000);  // the newest value always arrives
  CHECK_FALSE(box.read(s));
}

TEST_CASE("A step stops a virtual run: no release after it, the clock left at its deadline", "[control][executive]") {
  control::Executive ex;
  hal::VirtualClock clock(5'000);
  int servo = 0, probe = 0;
  ex.add(rates::kProbe, [&](std::int64_t t) {
    ++probe;
    CHECK(t - ex.start_ns() == probe * rates::kProbe.period_ns);
    if (probe == 3) ex.stop();
  });
  ex.add(rates::kServo, [&](std::int64_t) { ++servo; });
  ex.run_virtual(clock, 1'000'000'000);
  CHECK(probe == 3);
  CHECK(ex.start_ns() == 5'000);
  CHECK(clock.now_ns() == 5'000 + 3 * rates::kProbe.period_ns);
  // Servo releases up to the stop (ties go to the group added first: the probe).
  CHECK(servo == (3 * rates::kProbe.period_ns - 1) / rates::kServo.period_ns);
  // A new run starts afresh.
  probe = 0;
  ex.run_virtual(clock, 2 * rates::kProbe.period_ns);
  CHECK(probe == 2);
}

TEST_CASE("The SPSC queue hands every sample across threads in order, or counts it dropped", "[control][executive]") {
  CHECK_THROWS_AS(control::SpscQueue<int>(6), std::invalid_argument);
  control::SpscQueue<std::int64_t> q(4);
  for (int i = 0; i < 4; ++i) REQUIRE(q.push(i));
  CHECK_FALSE(q.push(99));
  CHECK(q.dropped() == 1);
  std::int64_t v = -1;
  REQUIRE(q.pop(v));
  CHECK(v == 0);
  while (q.pop(v)) {
  }
  CHECK(v == 3);
  CHECK_FALSE(q.pop(v));
  // Two threads: every value that was accepted arrives once, in order.
  control::SpscQueue<std::int64_t> big(64);
  constexpr std::int64_t kN = 200'000;
  std::atomic<std::int64_t> accepted{0};
  std::thread producer([&] {
    for (std::int64_t i = 0; i < kN; ++i) {
      while (!big.push(i)) {
      }
      accepted.fetch_add(1);
    }
  });
  std::int64_t expect = 0;
  bool ordered = true;
  while (expect < kN) {
    std::int64_t x = 0;
    if (big.pop(x)) {
      ordered = ordered && x == expect;
      ++expect;
    }
  }
  producer.join();
  CHECK(ordered);
  CHECK(accepted.load() == kN);
}

TEST_CASE("Threads prepared ahead run their groups once released; unused ones are joined", "[control][executive]") {
  const rates::RateGroup fast{"fast", 1000.0, rates::period_from_hz(1000.0), 0, rates::period_from_hz(1000.0), 0};
  const rates::RateGroup slow{"slow", 100.0, rates::period_from_hz(100.0), 0, rates::period_from_hz(100.0), 0};
  SECTION("released by run_realtime") {
    control::Executive ex;
    ex.prepare_realtime({fast, slow});
    CHECK(ex.prepared_threads() == 2);
    CHECK_THROWS_AS(ex.prepare_realtime({fast}), std::logic_error);
    std::atomic<int> nf{0}, ns{0};
    std::atomic<bool> on_caller{false};
    const auto caller = std::this_thread::get_id();
    ex.add(fast, [&](std::int64_t) {
      ++nf;
      if (std::this_thread::get_id() == caller) on_caller = true;
    });
    ex.add(slow, [&](std::int64_t) { ++ns; });
    const auto report = ex.run_realtime(100'000'000);
    CHECK(ex.prepared_threads() == 0);
    CHECK_FALSE(on_caller.load());
    CHECK(nf.load() + static_cast<int>(ex.stats(0).missed) >= 90);
    CHECK(ns.load() >= 5);
    REQUIRE(report.notes.size() == 3);  // memory, then one per group in order
    CHECK_THAT(report.notes[1], Catch::StartsWith("fast: SCHED_OTHER"));
    CHECK_THAT(report.notes[2], Catch::StartsWith("slow: SCHED_OTHER"));
    // Prepared again after a run, for another.
    ex.prepare_realtime({fast, slow});
    (void)ex.run_realtime(20'000'000);
    CHECK(nf.load() > 90);
  }
  SECTION("groups other than the plan are refused, the threads joined") {
    control::Executive ex;
    ex.prepare_realtime({fast, slow});
    ex.add(slow, [](std::int64_t) {});
    ex.add(fast, [](std::int64_t) {});
    CHECK_THROWS_AS(ex.run_realtime(10'000'000), std::logic_error);
    CHECK(ex.prepared_threads() == 0);
  }
  SECTION("never released: the destructor joins them") {
    control::Executive ex;
    ex.prepare_realtime({fast, slow});
  }
}

TEST_CASE("ScopedFifo restores the thread's policy, or says why it was refused", "[control][executive]") {
  int policy = -1;
  sched_param sp{};
  REQUIRE(pthread_getschedparam(pthread_self(), &policy, &sp) == 0);
  {
    const control::ScopedFifo fifo(10);
    CHECK_THAT(fifo.note(), Catch::StartsWith("SCHED_FIFO 10"));
    int now = -1;
    sched_param nsp{};
    REQUIRE(pthread_getschedparam(pthread_self(), &now, &nsp) == 0);
    CHECK((now == SCHED_FIFO) == fifo.granted());
    if (!fifo.granted()) CHECK_THAT(fifo.note(), Catch::Contains("refused"));
  }
  int after = -1;
  sched_param asp{};
  REQUIRE(pthread_getschedparam(pthread_self(), &after, &asp) == 0);
  CHECK(after == policy);
  CHECK(asp.sched_priority == sp.sched_priority);
}
