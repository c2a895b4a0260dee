// The CANopen motion-platform master (CanopenStage) against the bench's simulated CiA 402 drives on
// the other end of a socketpair carrying real struct can_frame records: bring-up, profile runs, and
// the failures a lab meets (drive fault, following error, SDO abort and timeout, a node that never
// boots, heartbeat loss, a drive without cyclic synchronous position).
#include <catch2/catch.hpp>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "ts/hal/canopen/stage.hpp"
#include "ts/hal/clock.hpp"
#include "ts/hal/mock/simulated_drives.hpp"
#include "ts/hal/motion.hpp"
#include "ts/io/canopen.hpp"

using namespace ts;
namespace co = ts::io::canopen;
using Catch::Matchers::Contains;

namespace {

struct Bench {
  io::CanSocket master;
  hal::RealClock clock;
  std::unique_ptr<hal::mock::SimulatedDrives> drives;
  std::unique_ptr<hal::canopen::CanopenStage> stage;
  std::vector<std::string> log;

  explicit Bench(std::vector<int> sim_nodes = {1, 2, 3}, hal::canopen::StageConfig cfg = {}) {
    auto [a, b] = io::CanSocket::pair("sim");
    master = std::move(a);
    drives = std::make_unique<hal::mock::SimulatedDrives>(std::move(b), std::move(sim_nodes), 7);
    cfg.boot_timeout_ns = 300'000'000;
    cfg.log = [this](const std::string& s) { log.push_back(s); };
    stage = std::make_unique<hal::canopen::CanopenStage>(master, clock, cfg);
  }
  ~Bench() { stage.reset(); }  // the master brings the drives down before they go away

  void bring_up() {
    const Status c = stage->configure();
    INFO(stage->fault_text());
    REQUIRE(c.is_ok());
    const Status a = stage->activate();
    INFO(stage->fault_text());
    REQUIRE(a.is_ok());
  }
};

/// Frames take time to cross the bus and be handled by the drives' thread: poll for a drive state.
template <typename Pred>
bool eventually(Pred pred) {
  for (int i = 0; i < 500; ++i) {
    if (pred()) {
      return true;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  return pred();
}

double quantum_m(const hal::canopen::CanopenStage& s) { return 1.0 / s.scale(); }

}  // namespace

TEST_CASE("Bring-up: NMT, SDO configuration, PDO mapping and the CiA 402 enable sequence", "[hal][canopen][stage]") {
  Bench b;
  b.bring_up();
  CHECK(b.stage->state() == hal::LifecycleState::active);
  for (const int node : {1, 2, 3}) {
    CHECK(eventually(
        [&] { return b.drives->snapshot(node).nmt_state == static_cast<std::uint8_t>(co::NmtState::operational); }));
    const auto snap = b.drives->snapshot(node);
    CHECK(snap.mode == static_cast<std::int8_t>(co::Mode::cyclic_synchronous_position));
    CHECK(snap.heartbeat_ms == 100);
    CHECK(snap.controlwords == std::vector<std::uint16_t>{0x06, 0x07, 0x0F});
    CHECK(co::drive_state(snap.statusword) == co::DriveState::operation_enabled);
  }
  for (const auto& ax : b.stage->axes()) {
    CHECK(ax.device_name == "tissue-scan simulated CiA 402 drive");  // segmented upload
    CHECK(ax.home_counts == b.drives->snapshot(ax.node).position);
    CHECK(ax.mode == co::Mode::cyclic_synchronous_position);
  }
  // Reads work, commands flow, and the bring-down leaves the amplifiers off.
  hal::StageState st;
  REQUIRE(b.stage->command_position(Vec3::Zero()).is_ok());
  REQUIRE(b.stage->read(st).is_ok());
  CHECK(st.enabled == std::array<bool, 3>{true, true, true});
  CHECK(st.position_m.norm() == 0.0);
  REQUIRE(b.stage->deactivate().is_ok());
  for (const int node : {1, 2, 3}) {
    CHECK(eventually([&] {
      return b.drives->snapshot(node).nmt_state == static_cast<std::uint8_t>(co::NmtState::pre_operational);
    }));
    CHECK(co::drive_state(b.drives->snapshot(node).statusword) == co::DriveState::ready_to_switch_on);
  }
  CHECK(b.stage->command_position(Vec3::Zero()).code() == StatusCode::error);  // refused when inactive
}

TEST_CASE("A profile run follows the profile within the drive's quantisation", "[hal][canopen][stage]") {
  Bench b;
  b.bring_up();
  const hal::TissueMotion motion({hal::MotionKind::profile1, hal::Axis::y, 1});
  const double dt = 1.0 / b.stage->config().rate_hz;
  double worst = 0.0, peak = 0.0;
  int fresh = 0;
  Vec3 previous = Vec3::Zero();
  for (int k = 0; k <= 300; ++k) {  // one 3 s period
    const Vec3 target = motion.pose(k * dt).translation();
    const Status s = b.stage->command_position(target);
    REQUIRE(s.is_ok());
    hal::StageState st;
    REQUIRE(b.stage->read(st).is_ok());
    // CSP: the sample of SYNC k is the target actuated at SYNC k-1. A cycle whose TPDOs missed the
    // reply budget (a loaded machine) carries an older sample: not a sample of this cycle.
    if (k > 0 && b.stage->last_reply_ns() >= 0) {
      worst = std::max(worst, (st.position_m - previous).cwiseAbs().maxCoeff());
      peak = std::max(peak, std::abs(st.position_m.y()));
      ++fresh;
    }
    previous = target;
  }
  CHECK(fresh > 280);
  CHECK(worst <= 0.5 * quantum_m(*b.stage) + 1e-12);
  CHECK(peak == Approx(1.5e-3).margin(2 * quantum_m(*b.stage)));  // 1.5 sin(2 pi t / 3) mm
  // The drive itself is where the master last read it (its next move happens at the next SYNC).
  const auto& ax = b.stage->axes()[1];
  CHECK(eventually([&] { return b.drives->snapshot(ax.node).syncs == b.stage->cycles(); }));
  // At the last SYNC the drive reached the target of the cycle before it, exactly in counts.
  const auto expected = ax.home_counts + static_cast<std::int32_t>(
                                             std::lround(motion.pose(299 * dt).translation().y() * b.stage->scale()));
  CHECK(b.drives->snapshot(ax.node).position == expected);
  CHECK(ax.late_tpdos < 10);  // late replies are counted; on an idle machine there are none
}

TEST_CASE("A drive fault mid-run stops all axes and is reported", "[hal][canopen][stage]") {
  Bench b;
  b.bring_up();
  b.drives->inject_fault(2, 40, 0x2310);
  const hal::TissueMotion motion({hal::MotionKind::profile3, hal::Axis::x, 1});
  Status s;
  int k = 0;
  for (; k < 100 && s.is_ok(); ++k) {
    s = b.stage->command_position(motion.pose(k * 0.01).translation());
  }
  REQUIRE(s.code() == StatusCode::deactivate);
  CHECK(k <= 45);  // the EMCY at SYNC 40, seen within a few cycles even on a loaded machine
  CHECK_THAT(b.stage->fault_text(), Contains("node 2") && Contains("EMCY 0x2310") && Contains("all axes stopped"));
  CHECK((b.stage->axes()[1].faults & hal::stage_fault::kDriveFault) != 0);
  // The other axes received quick stop: switch on disabled, amplifiers off.
  for (const int node : {1, 3}) {
    CHECK(eventually(
        [&] { return co::drive_state(b.drives->snapshot(node).statusword) == co::DriveState::switch_on_disabled; }));
  }
  CHECK(co::drive_state(b.drives->snapshot(2).statusword) == co::DriveState::fault);
  // Every later cycle keeps saying so; reads report it too.
  CHECK(b.stage->command_position(Vec3::Zero()).code() == StatusCode::deactivate);
  hal::StageState st;
  CHECK(b.stage->read(st).code() == StatusCode::deactivate);
  CHECK_FALSE(st.enabled[0]);
  // Re-activation resets the fault and enables again.
  (void)b.stage->deactivate();
  REQUIRE(b.stage->activate().is_ok());
  CHECK(b.drives->snapshot(2).controlwords.back() == 0x0F);
}

TEST_CASE("A step beyond the following-error window faults the drive", "[hal][canopen][stage]") {
  Bench b;
  b.bring_up();
  Status s = b.stage->command_position(Vec3(0.0, 0.0, 0.010));  // 10 mm in one 10 ms cycle
  for (int k = 0; k < 5 && s.is_ok(); ++k) {
    s = b.stage->command_position(Vec3(0.0, 0.0, 0.010));
  }
  REQUIRE(s.code() == StatusCode::deactivate);
  CHECK_THAT(b.stage->fault_text(), Contains("node 3") && Contains("0x8611"));
  CHECK((b.stage->axes()[2].faults & hal::stage_fault::kFollowingError) != 0);
}

TEST_CASE("An SDO abort during configuration is reported with its code", "[hal][canopen][stage]") {
  Bench b;
  b.drives->refuse(3, co::kFollowingErrorWindow, 0, co::kAbortValueRange);
  const Status s = b.stage->configure();
  REQUIRE(s.code() == StatusCode::error);
  CHECK_THAT(b.stage->fault_text(), Contains("node 3") && Contains("0x6065") && Contains("0x06090030"));
  CHECK(b.stage->state() == hal::LifecycleState::unconfigured);
}

TEST_CASE("An SDO timeout is reported with the node and object", "[hal][canopen][stage]") {
  Bench b;
  b.drives->refuse(2, co::kModesOfOperation, 0, 0);  // 0: no answer at all
  const Status s = b.stage->configure();
  REQUIRE(s.code() == StatusCode::error);
  CHECK_THAT(b.stage->fault_text(), Contains("node 2") && Contains("0x6060") && Contains("no answer within 100 ms"));
}

TEST_CASE("A node that never boots is named, without a hang", "[hal][canopen][stage]") {
  hal::canopen::StageConfig cfg;
  cfg.nodes = {1, 2, 4};
  Bench b({1, 2, 3}, cfg);
  const Status s = b.stage->configure();
  REQUIRE(s.code() == StatusCode::error);
  CHECK_THAT(b.stage->fault_text(), Contains("node 4 (z axis) sent no boot-up within 300 ms"));
}

TEST_CASE("Heartbeat loss is detected within its timeout", "[hal][canopen][stage]") {
  hal::canopen::StageConfig cfg;
  cfg.max_missed_tpdos = 1'000'000;  // only the heartbeat consumer may notice
  Bench b({1, 2, 3}, cfg);
  b.bring_up();
  b.drives->silence(1, 20);
  hal::RealClock clock;
  const std::int64_t period = rates::period_from_hz(cfg.rate_hz);
  std::int64_t next = clock.now_ns();
  Status s;
  for (int k = 0; k < 200 && s.is_ok(); ++k) {
    s = b.stage->command_position(Vec3::Zero());
    next += period;
    clock.sleep_until_ns(next);
  }
  const std::int64_t detected_ns = clock.now_ns();
  REQUIRE(s.code() == StatusCode::deactivate);
  CHECK_THAT(b.stage->fault_text(), Contains("node 1 (x axis): heartbeat lost"));
  CHECK((b.stage->axes()[0].faults & hal::stage_fault::kCommunication) != 0);
  // Measured from the last heartbeat the master received (not from when the drive fell silent as
  // the master saw it: a drives' thread kept off the CPU, as in a loaded sanitizer run, delays its
  // TPDOs and its heartbeats alike): the consumer fires once its timeout has passed, at the first
  // check after, i.e. within a cycle and a sleep.
  const double since_last_ms = static_cast<double>(detected_ns - b.stage->axes()[0].last_heartbeat_ns) * 1e-6;
  const double timeout_ms = static_cast<double>(cfg.heartbeat_timeout_ns) * 1e-6;
  CHECK(since_last_ms >= timeout_ms);
  CHECK(since_last_ms <= timeout_ms + 1e-6 * static_cast<double>(period) + 30.0);
}

TEST_CASE("Without cyclic synchronous position the master falls back to profile position", "[hal][canopen][stage]") {
  Bench b;
  b.drives->disable_csp(2);
  b.bring_up();
  CHECK(b.stage->axes()[1].mode == co::Mode::profile_position);
  CHECK(b.stage->axes()[0].mode == co::Mode::cyclic_synchronous_position);
  bool logged = false;
  for (const auto& line : b.log) {
    logged = logged || line.find("node 2: cyclic synchronous position refused") != std::string::npos;
  }
  CHECK(logged);
  // A 1 mm move at the 20 mm/s profile velocity arrives within a few cycles and stays.
  for (int k = 0; k < 20; ++k) {
    REQUIRE(b.stage->command_position(Vec3(0.0, 0.001, 0.0)).is_ok());
  }
  hal::StageState st;
  REQUIRE(b.stage->read(st).is_ok());
  CHECK(st.position_m.y() == Approx(0.001).margin(quantum_m(*b.stage)));
}

TEST_CASE("The candump log of a run shows the bring-up, SYNC and the profile's targets", "[hal][canopen][stage]") {
  const std::string path = (std::filesystem::temp_directory_path() / "ts_test_stage.log").string();
  std::uint64_t cycles = 0;
  std::array<std::int32_t, 3> home{};
  {
    io::CandumpWriter writer(path);
    Bench b;
    b.master.set_log(&writer);
    b.bring_up();
    const hal::TissueMotion motion({hal::MotionKind::profile1, hal::Axis::x, 1});
    for (int k = 0; k <= 300; ++k) {
      REQUIRE(b.stage->command_position(motion.pose(k * 0.01).translation()).is_ok());
    }
    cycles = b.stage->cycles();
    for (std::size_t a = 0; a < 3; ++a) {
      home[a] = b.stage->axes()[a].home_counts;
    }
    b.stage->finalize();
    b.master.set_log(nullptr);
  }
  const auto records = io::read_candump(path);
  std::array<std::vector<std::uint16_t>, 3> controlwords;
  std::array<bool, 3> started{};
  std::uint64_t syncs = 0;
  std::vector<double> x_targets_mm;
  for (const auto& r : records) {
    const can_frame& f = r.frame;
    CHECK(r.iface == "sim");
    const int id = static_cast<int>(f.can_id & CAN_SFF_MASK);
    if (id >= 0x601 && id <= 0x603 && f.data[0] == 0x2B && f.data[1] == 0x40 && f.data[2] == 0x60) {
      controlwords[static_cast<std::size_t>(id - 0x601)].push_back(
          static_cast<std::uint16_t>(f.data[4] | f.data[5] << 8));
    } else if (id == 0x000 && f.data[0] == 0x01) {
      const int node = f.data[1];
      REQUIRE((node >= 1 && node <= 3));
      CHECK(controlwords[static_cast<std::size_t>(node - 1)].size() == 3);  // enabled before NMT start
      started[static_cast<std::size_t>(node - 1)] = true;
    } else if (id == 0x080 && f.can_dlc == 0) {
      ++syncs;
    } else if (id == 0x201 && f.data[0] == 0x0F) {
      std::int32_t t = 0;
      std::memcpy(&t, f.data + 2, 4);
      x_targets_mm.push_back((t - home[0]) * 1e-3);  // 1000 counts/mm
    }
  }
  for (std::size_t a = 0; a < 3; ++a) {
    CHECK(started[a]);
    REQUIRE(controlwords[a].size() >= 3);
    CHECK(std::vector<std::uint16_t>(controlwords[a].begin(), controlwords[a].begin() + 3) ==
          std::vector<std::uint16_t>{0x06, 0x07, 0x0F});
    CHECK(controlwords[a].back() == 0x06);  // bring-down: shutdown, amplifiers off
  }
  CHECK(syncs == cycles);
  REQUIRE(x_targets_mm.size() == 301);
  for (std::size_t k = 0; k < x_targets_mm.size(); ++k) {
    const double expected = 1.5 * std::sin(2.0 * M_PI * static_cast<double>(k) * 0.01 / 3.0);
    CHECK(x_targets_mm[k] == Approx(expected).margin(0.0005 + 1e-9));
  }
}
