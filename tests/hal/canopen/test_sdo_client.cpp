// The SDO client against a scripted SDO server on the other end of a socketpair carrying real
// struct can_frame records.
#include <sys/socket.h>
#include <catch2/catch.hpp>

#include <atomic>
#include <cstring>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "ts/hal/canopen/sdo_client.hpp"
#include "ts/io/canopen.hpp"

using namespace ts;
namespace co = ts::io::canopen;

namespace {

constexpr int kNode = 3;
const std::string kName = "tissue-scan drive";  // 17 bytes: three upload segments

// Answers like a drive's SDO server: 0x6040 writable, 0x6041 = 0x0637, 0x1008 the device name
// (segmented), 0x1010 a segmented write target, 0x2000 absent (abort), 0x3000 silent.
struct Server {
  io::CanSocket sock;
  std::atomic<bool> stop{false};
  std::mutex mutex;  // guards written
  std::vector<std::uint8_t> written;
  std::atomic<std::uint32_t> last_abort_seen{0};
  std::thread thread;

  explicit Server(io::CanSocket s) : sock(std::move(s)), thread([this] { run(); }) {}
  ~Server() {
    stop = true;
    thread.join();
  }
  void reply(std::initializer_list<std::uint8_t> d) { (void)sock.send(io::make_can_frame(co::kSdoTxBase + kNode, d)); }
  void run() {
    std::size_t up_pos = 0;
    while (!stop) {
      can_frame f{};
      if (sock.receive(f, nullptr, 5'000'000) != 1 || f.can_id != co::kSdoRxBase + kNode) {
        continue;
      }
      const std::uint8_t cmd = f.data[0];
      const std::uint16_t index = static_cast<std::uint16_t>(f.data[1] | f.data[2] << 8);
      const std::uint8_t i0 = f.data[1], i1 = f.data[2], sub = f.data[3];
      if (cmd == 0x80) {
        std::uint32_t code = 0;
        std::memcpy(&code, f.data + 4, 4);
        last_abort_seen = code;
      } else if (((cmd & 0xE0) == 0x20 && index == 0x6040) || (cmd == 0x21 && index == 0x1010)) {
        reply({0x60, i0, i1, sub, 0, 0, 0, 0});
      } else if ((cmd & 0xE0) == 0x00) {  // download segment
        const int n = 7 - ((cmd >> 1) & 7);
        {
          const std::lock_guard<std::mutex> lock(mutex);
          written.insert(written.end(), f.data + 1, f.data + 1 + n);
        }
        reply({static_cast<std::uint8_t>(0x20 | (cmd & 0x10)), 0, 0, 0, 0, 0, 0, 0});
      } else if (cmd == 0x40 && index == 0x6041) {
        reply({0x4B, i0, i1, sub, 0x37, 0x06, 0, 0});
      } else if (cmd == 0x40 && index == 0x1008) {
        up_pos = 0;
        reply({0x41, i0, i1, sub, static_cast<std::uint8_t>(kName.size()), 0, 0, 0});
      } else if ((cmd & 0xEF) == 0x60) {  // upload segment request
        const std::size_t n = std::min<std::size_t>(7, kName.size() - up_pos);
        const bool last = up_pos + n >= kName.size();
        can_frame r = io::make_can_frame(co::kSdoTxBase + kNode, {0, 0, 0, 0, 0, 0, 0, 0});
        r.data[0] = static_cast<std::uint8_t>((cmd & 0x10) | (7 - n) << 1 | (last ? 1 : 0));
        std::memcpy(r.data + 1, kName.data() + up_pos, n);
        up_pos += n;
        (void)sock.send(r);
      } else if (cmd == 0x40 && index == 0x2000) {
        reply({0x80, i0, i1, sub, 0x00, 0x00, 0x02, 0x06});  // 0x06020000 little endian
      }
      // 0x3000: silence
    }
  }
};

std::pair<io::CanSocket, io::CanSocket> bus() {
  int sv[2];
  REQUIRE(::socketpair(AF_UNIX, SOCK_SEQPACKET, 0, sv) == 0);
  return {io::CanSocket::adopt(sv[0], "master"), io::CanSocket::adopt(sv[1], "drive")};
}

}  // namespace

TEST_CASE("SDO expedited and segmented transfers, abort and timeout", "[hal][canopen][sdo]") {
  auto [master, drive] = bus();
  Server server(std::move(drive));
  hal::canopen::SdoClient sdo(master, kNode, 100'000'000);

  CHECK(sdo.write(co::kControlword, 0, co::controlword::kShutdown, 2).is_ok());
  std::uint32_t sw = 0;
  REQUIRE(sdo.read_u32(co::kStatusword, 0, sw).is_ok());
  CHECK(co::drive_state(static_cast<std::uint16_t>(sw)) == co::DriveState::operation_enabled);

  std::vector<std::uint8_t> name;
  REQUIRE(sdo.read(0x1008, 0, name).is_ok());
  CHECK(std::string(name.begin(), name.end()) == kName);

  const std::string blob = "0123456789";
  CHECK(sdo.write_bytes(0x1010, 1, {reinterpret_cast<const std::uint8_t*>(blob.data()), blob.size()}).is_ok());

  std::uint32_t v = 0;
  const Status absent = sdo.read_u32(0x2000, 0, v);
  CHECK_FALSE(absent.is_ok());
  CHECK(sdo.last_abort() == 0x06020000u);
  CHECK(std::string(absent.reason()).find("0x06020000 (object does not exist") != std::string::npos);

  const Status silent = sdo.read_u32(0x3000, 0, v);
  CHECK_FALSE(silent.is_ok());
  CHECK(sdo.last_abort() == co::kAbortTimeout);
  CHECK(std::string(silent.reason()).find("no answer within 100 ms") != std::string::npos);
  std::this_thread::sleep_for(std::chrono::milliseconds(30));
  CHECK(server.last_abort_seen == co::kAbortTimeout);  // the client told the server
  {
    const std::lock_guard<std::mutex> lock(server.mutex);
    CHECK(std::string(server.written.begin(), server.written.end()) == blob);
  }
  CHECK_THROWS_AS(hal::canopen::SdoClient(master, 0), std::invalid_argument);
}
