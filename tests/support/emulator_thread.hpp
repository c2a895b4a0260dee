// A board emulator serving on an ephemeral loopback port in a thread of the test, for the host-side
// tests of the port, the qla backend and the arm over the wire.
#pragma once

#include <atomic>
#include <thread>

#include "ts/firmware_bridge/board_emulator.hpp"

namespace ts::test {

inline fw::EmulatorConfig loopback_emulator_config() {
  fw::EmulatorConfig c;
  c.bind = {0x7F000001, 0};  // ephemeral port: tests never collide with a real emulator
  return c;
}

/// Serves `emu` (opened here) until destroyed.
class EmulatorThread {
 public:
  explicit EmulatorThread(fw::BoardEmulator& emu) : emu_(emu) {
    emu_.open();
    thread_ = std::thread([this] { emu_.serve(stop_); });
  }
  ~EmulatorThread() { stop(); }
  EmulatorThread(const EmulatorThread&) = delete;
  EmulatorThread& operator=(const EmulatorThread&) = delete;
  void stop() {
    stop_ = true;
    if (thread_.joinable()) thread_.join();
  }
  [[nodiscard]] io::Endpoint endpoint() const { return emu_.local(); }

 private:
  fw::BoardEmulator& emu_;
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

}  // namespace ts::test
