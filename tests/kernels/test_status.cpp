#include <catch2/catch.hpp>
#include <cerrno>
#include <cstring>
#include <string>
#include <thread>
#include <vector>

#include "ts/core/errno_text.hpp"
#include "ts/core/rates.hpp"
#include "ts/core/status.hpp"

using ts::Status;
using ts::StatusCode;

TEST_CASE("Status carries outcome and a formatted reason", "[core][status]") {
  const Status ok = Status::ok();
  CHECK(ok.is_ok());
  CHECK(static_cast<bool>(ok));
  CHECK(ok.reason().empty());

  const Status e = Status::error("board %d: no reply within %.1f ms", 7, 0.4);
  CHECK_FALSE(e.is_ok());
  CHECK(e.code() == StatusCode::error);
  CHECK(e.reason() == "board 7: no reply within 0.4 ms");

  const Status d = Status::deactivate("watchdog expired on board %d", 6);
  CHECK(d.code() == StatusCode::deactivate);
  CHECK(ts::to_string(d.code()) == "deactivate");
}

TEST_CASE("Status truncates long reasons without overflowing", "[core][status]") {
  const std::string longtext(500, 'x');
  const Status e = Status::error("%s", longtext.c_str());
  CHECK(e.reason().size() == Status::kReasonCapacity - 1);
}

TEST_CASE("Status::merge keeps the most severe outcome and its first reason", "[core][status]") {
  Status s = Status::ok();
  s.merge(Status::ok());
  CHECK(s.is_ok());
  s.merge(Status::error("first"));
  s.merge(Status::error("second"));
  CHECK(s.reason() == "first");
  s.merge(Status::deactivate("power lost"));
  s.merge(Status::error("third"));
  CHECK(s.code() == StatusCode::deactivate);
  CHECK(s.reason() == "power lost");
}

TEST_CASE("The rates table is consistent", "[core][rates]") {
  using namespace ts::rates;
  CHECK(kServo.period_ns == 666'667);
  CHECK(kProbe.period_ns == 40'000'000);
  CHECK(kTissue.period_ns == 100'000'000);
  for (const auto& g : kAllGroups) {
    INFO(g.name);
    CHECK(g.deadline_ns <= g.period_ns);
    CHECK(g.priority >= 0);
    CHECK(g.priority <= 99);
  }
  // Only the servo loop is SCHED_FIFO: vision that saturates the CPUs must not bring on the kernel's
  // real-time throttling, which would stop the servo too. The probe loop is niced above the tissue
  // loop. The board budget fits in one servo period.
  CHECK(kServo.priority > 0);
  CHECK(kProbe.priority == 0);
  CHECK(kTissue.priority == 0);
  CHECK(kProbe.nice < kTissue.nice);
  CHECK(kProbe.nice >= -20);
  CHECK(kBoardCycleTimeout_ns < kServo.period_ns);
  CHECK(kMaxStaleReads * kServo.period_ns < kBoardWatchdog_ns);
}

TEST_CASE("errno_text gives each thread the C library's own text", "[core][errno]") {
  CHECK(std::string(ts::errno_text(ENOENT).c_str()) == "No such file or directory");
  CHECK(std::string(ts::errno_text(0).c_str()) == "Success");
  // An unknown value: glibc writes its number into the caller's buffer, the case a shared buffer
  // would race on. Two threads with different values each read their own.
  std::vector<std::string> seen(2);
  std::vector<std::thread> threads;
  for (int t = 0; t < 2; ++t) {
    threads.emplace_back([t, &seen] {
      bool same = true;
      for (int i = 0; i < 20000; ++i) {
        const std::string text = ts::errno_text(100000 + t).c_str();
        same = same && text == "Unknown error " + std::to_string(100000 + t);
      }
      seen[static_cast<std::size_t>(t)] = same ? "ok" : "clobbered";
    });
  }
  for (auto& th : threads) th.join();
  CHECK(seen[0] == "ok");
  CHECK(seen[1] == "ok");
}
