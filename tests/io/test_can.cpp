// SocketCAN transport through a socketpair carrying real struct can_frame records (this kernel has
// no AF_CAN), and the candump log format.
#include <linux/can/error.h>
#include <sys/socket.h>
#include <catch2/catch.hpp>

#include <cstring>
#include <string>

#include "ts/io/can.hpp"
#include "ts/io/errors.hpp"

using ts::io::CanSocket;

namespace {

std::pair<CanSocket, CanSocket> pair_of_sockets() {
  int sv[2];
  REQUIRE(::socketpair(AF_UNIX, SOCK_SEQPACKET, 0, sv) == 0);
  return {CanSocket::adopt(sv[0], "a"), CanSocket::adopt(sv[1], "b")};
}

can_frame frame(canid_t id, std::initializer_list<std::uint8_t> data) { return ts::io::make_can_frame(id, data); }

}  // namespace

TEST_CASE("Frames cross the socketpair with timestamps", "[io][can]") {
  auto [a, b] = pair_of_sockets();
  REQUIRE(a.send(frame(0x601, {0x40, 0x41, 0x60, 0x00})) == 0);
  can_frame got{};
  std::int64_t t = 0;
  REQUIRE(b.receive(got, &t, 100'000'000) == 1);
  CHECK(got.can_id == 0x601u);
  CHECK(got.can_dlc == 4);
  CHECK(got.data[1] == 0x41);
  CHECK(t > 1'600'000'000LL * 1'000'000'000LL);
  CHECK(b.receive(got, &t, 1'000'000) == 0);  // nothing more: timeout, no hang
}

TEST_CASE("Receive filters and error frames", "[io][can]") {
  auto [a, b] = pair_of_sockets();
  const can_filter only_581[] = {{0x581, CAN_SFF_MASK}};
  b.set_filters(only_581);
  REQUIRE(a.send(frame(0x701, {0x05})) == 0);
  REQUIRE(a.send(frame(0x581, {0x60})) == 0);
  can_frame err{};
  err.can_id = CAN_ERR_FLAG | CAN_ERR_BUSOFF;
  err.can_dlc = CAN_ERR_DLC;
  REQUIRE(a.send(err) == 0);
  can_frame got{};
  REQUIRE(b.receive(got, nullptr, 100'000'000) == 1);
  CHECK(got.can_id == 0x581u);  // 0x701 filtered out
  REQUIRE(b.receive(got, nullptr, 100'000'000) == 1);
  CHECK(ts::io::describe_error_frame(got) == "bus-off");
  b.set_error_frames(false);
  REQUIRE(a.send(err) == 0);
  CHECK(b.receive(got, nullptr, 5'000'000) == 0);
}

TEST_CASE("A full socket queues a bounded number of frames, then drops and counts", "[io][can]") {
  auto [a, b] = pair_of_sockets();
  int sent = 0;
  while (a.queued() == 0 && sent < 100000) {  // fill the kernel buffer until frames start to queue
    REQUIRE(a.send(frame(0x200, {1, 2, 3, 4, 5, 6, 7, 8})) == 0);
    ++sent;
  }
  REQUIRE(a.queued() == 1);
  for (std::size_t i = 1; i < CanSocket::kQueueCapacity; ++i) {
    REQUIRE(a.send(frame(0x200, {})) == 0);
  }
  CHECK(a.queued() == CanSocket::kQueueCapacity);
  CHECK(a.send(frame(0x200, {})) == -ENOBUFS);
  CHECK(a.dropped() == 1);
  // Draining the peer lets the queue go out again.
  can_frame got{};
  while (b.receive(got, nullptr, 0) == 1) {
  }
  CHECK(a.flush() < CanSocket::kQueueCapacity);
}

TEST_CASE("Opening a CAN interface here fails with a message that says what to do", "[io][can]") {
  try {
    (void)CanSocket::open("can0");
    SUCCEED("this kernel has SocketCAN and a can0");
  } catch (const ts::io::InputError& e) {
    const std::string msg = e.what();
    CHECK(msg.find("can0") != std::string::npos);
    CHECK((msg.find("AF_CAN") != std::string::npos || msg.find("ip link") != std::string::npos));
  }
  CHECK_THROWS_AS(CanSocket::open(""), ts::io::InputError);
}

TEST_CASE("candump lines round-trip", "[io][can][candump]") {
  ts::io::CandumpRecord r;
  r.time_ns = 1'700'000'000'123'456'000LL;
  r.iface = "vcan0";
  r.frame = frame(0x601, {0x2B, 0x40, 0x60, 0x00, 0x0F, 0x00});
  CHECK(ts::io::format_candump(r) == "(1700000000.123456) vcan0 601#2B4060000F00");
  const auto back = ts::io::parse_candump("(1700000000.123456) vcan0 601#2B4060000F00");
  CHECK(back.time_ns == r.time_ns);
  CHECK(back.iface == "vcan0");
  CHECK(std::memcmp(back.frame.data, r.frame.data, 6) == 0);
  CHECK(back.frame.can_dlc == 6);
  const auto ext = ts::io::parse_candump("(1.000001) can0 12345678#");
  CHECK(ext.frame.can_id == (0x12345678u | CAN_EFF_FLAG));
  CHECK(ts::io::format_candump(ext) == "(1.000001) can0 12345678#");
  const auto sync = ts::io::parse_candump("(0.000000) can0 080#");
  CHECK(sync.frame.can_dlc == 0);
  const auto rtr = ts::io::parse_candump("(2.500000) can0 705#R");
  CHECK((rtr.frame.can_id & CAN_RTR_FLAG) != 0);
  CHECK(ts::io::format_candump(rtr) == "(2.500000) can0 705#R");
}

TEST_CASE("Malformed candump lines name the place and the problem", "[io][can][candump]") {
  CHECK_THROWS_WITH(ts::io::parse_candump("1.0 can0 123#00", "run.log:3"), Catch::Contains("run.log:3"));
  CHECK_THROWS_WITH(ts::io::parse_candump("(1.000000) can0 12#00"), Catch::Contains("3 (standard) or 8"));
  CHECK_THROWS_WITH(ts::io::parse_candump("(1.000000) can0 123#0"), Catch::Contains("two hex digits"));
  CHECK_THROWS_WITH(ts::io::parse_candump("(1.000000) can0 123#GG"), Catch::Contains("not hexadecimal"));
  CHECK_THROWS_WITH(ts::io::parse_candump("(1.000000) can0 800#"), Catch::Contains("above 0x7FF"));
  CHECK_THROWS_WITH(ts::io::parse_candump("(1.000000) can0 123#001122334455667788"), Catch::Contains("0 to 8"));
  CHECK_THROWS_WITH(ts::io::parse_candump("(1.5) can0 123#"), Catch::Contains("seconds.microseconds"));
  {
    ts::io::CandumpWriter w("ts_test.log");
    ts::io::CandumpRecord r;
    r.time_ns = 5'000'000;
    r.iface = "sim";
    r.frame = frame(0x000, {0x01, 0x00});
    w.write(r);
  }
  const auto all = ts::io::read_candump("ts_test.log");
  REQUIRE(all.size() == 1);
  CHECK(ts::io::format_candump(all[0]) == "(0.005000) sim 000#0100");
  std::remove("ts_test.log");
  CHECK_THROWS_WITH(ts::io::read_candump("/nonexistent.log"), Catch::Contains("/nonexistent.log"));
}
