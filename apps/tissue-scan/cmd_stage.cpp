// `tissue-scan stage`: drive the 3-axis motion platform (three CiA 402 drives over CANopen) through
// a motion profile: bring the drives up, run the profile with SYNC at --rate, bring them down, and
// report the tracking error against the commanded profile. --can sim runs the bench's simulated
// drives on a local bus; --can IFACE a SocketCAN interface (can0, vcan0).
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include "cli.hpp"
#include "ts/core/rates.hpp"
#include "ts/hal/canopen/stage.hpp"
#include "ts/hal/clock.hpp"
#include "ts/hal/mock/simulated_drives.hpp"
#include "ts/hal/motion.hpp"
#include "ts/io/can.hpp"
#include "ts/io/errors.hpp"
#include "ts/io/json_output.hpp"

namespace ts::app {
namespace {

std::atomic<bool> g_stop{false};
extern "C" void on_stage_signal(int /*sig*/) { g_stop.store(true); }

int parse_int(const std::string& text, const std::string& what) {
  std::size_t used = 0;
  int v = 0;
  try {
    v = std::stoi(text, &used, 0);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used != text.size() || text.empty()) {
    throw io::InputError(what + ": '" + text + "' is not an integer");
  }
  return v;
}

std::array<int, 3> parse_nodes(const std::string& text) {
  const std::vector<int> ids = parse_node_ids(text, "--nodes");
  if (ids.size() != 3) {
    throw io::InputError("--nodes: '" + text + "' must be three node ids for the x, y and z drives, e.g. 1,2,3");
  }
  return {ids[0], ids[1], ids[2]};
}

}  // namespace

namespace {

std::vector<int> parse_id_list(const std::string& text, const std::string& option, int lo, int hi, const char* noun,
                               const char* example) {
  std::vector<int> ids;
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, ',')) {
    const int v = parse_int(item, option);
    if (v < lo || v > hi) {
      throw io::InputError(option + ": " + noun + " id " + item + " is outside " + std::to_string(lo) + ".." +
                           std::to_string(hi));
    }
    for (const int seen : ids) {
      if (seen == v) {
        throw io::InputError(option + ": " + noun + " id " + item + " is given twice");
      }
    }
    ids.push_back(v);
  }
  if (ids.empty()) {
    throw io::InputError(option + ": no " + noun + " ids (example: " + example + ")");
  }
  return ids;
}

}  // namespace

std::vector<int> parse_node_ids(const std::string& text, const std::string& option) {
  return parse_id_list(text, option, 1, 127, "node", "1,2,3");
}

std::vector<std::uint8_t> parse_board_ids(const std::string& text, const std::string& option) {
  const std::vector<int> ids = parse_id_list(text, option, 0, 15, "board", "6,7");
  return {ids.begin(), ids.end()};
}

namespace {

hal::MotionKind parse_stage_motion(const std::string& text) {
  const hal::MotionKind k = hal::parse_motion_kind(text);
  if (k == hal::MotionKind::in_hand) {
    throw io::InputError(
        "--motion in-hand is the paper's hand-held rotation; the 3-axis platform moves "
        "translations only (use profile1..3, free-form or static)");
  }
  return k;
}

/// Bench faults for --can sim: fault=NODE@SECONDS (EMCY 0x2310), silent=NODE[@SECONDS],
/// no-csp=NODE; comma separated.
struct SimFault {
  enum class Kind { fault, silent, no_csp } kind;
  int node;
  double at_s;
};
std::vector<SimFault> parse_sim_faults(const std::string& text) {
  std::vector<SimFault> out;
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, ',')) {
    const auto eq = item.find('=');
    const std::string key = item.substr(0, eq);
    const std::string value = eq == std::string::npos ? "" : item.substr(eq + 1);
    const auto at = value.find('@');
    SimFault f{SimFault::Kind::fault, 0, 0.0};
    if (key == "fault") {
      f.kind = SimFault::Kind::fault;
    } else if (key == "silent") {
      f.kind = SimFault::Kind::silent;
    } else if (key == "no-csp") {
      f.kind = SimFault::Kind::no_csp;
    } else {
      throw io::InputError("--sim-fault: unknown item '" + item +
                           "' (expected fault=NODE@SECONDS, silent=NODE[@SECONDS] or no-csp=NODE)");
    }
    f.node = parse_int(value.substr(0, at), "--sim-fault " + key);
    if (at != std::string::npos) {
      try {
        f.at_s = std::stod(value.substr(at + 1));
      } catch (const std::exception&) {
        throw io::InputError("--sim-fault " + key + ": '" + value.substr(at + 1) + "' is not a time in seconds");
      }
    }
    if (f.kind == SimFault::Kind::fault && !(f.at_s > 0.0)) {
      throw io::InputError("--sim-fault fault=NODE@SECONDS needs a time after the start, e.g. fault=2@3.5");
    }
    out.push_back(f);
  }
  return out;
}

struct Options {
  std::string motion;
  std::string axis = "x";
  double seconds = 10.0;
  std::string can = "sim";
  std::string nodes = "1,2,3";
  double rate = rates::kStageRate_hz;
  double counts_per_mm = 1000.0;
  std::string log;
  std::uint64_t seed = 1;
  std::string sim_fault;
  bool json = false;
};

struct AxisError {
  double sum_sq = 0.0, max_abs = 0.0, cmd_min = 1e9, cmd_max = -1e9;
  std::uint64_t n = 0;
};

const char* mode_name(io::canopen::Mode m) {
  return m == io::canopen::Mode::cyclic_synchronous_position ? "cyclic synchronous position" : "profile position";
}

int run(const Options& o) {
  const hal::MotionSpec spec{parse_stage_motion(o.motion), hal::parse_axis(o.axis), o.seed};
  const hal::TissueMotion motion(spec);
  hal::canopen::StageConfig cfg;
  cfg.nodes = parse_nodes(o.nodes);
  cfg.rate_hz = o.rate;
  cfg.counts_per_mm = o.counts_per_mm;
  cfg.log = [](const std::string& s) { std::fprintf(stderr, "stage: %s\n", s.c_str()); };
  const auto faults = o.sim_fault.empty() ? std::vector<SimFault>{} : parse_sim_faults(o.sim_fault);
  if (!faults.empty() && o.can != "sim") {
    throw io::InputError("--sim-fault needs --can sim (it injects faults into the simulated drives)");
  }

  std::optional<io::CandumpWriter> writer;
  if (!o.log.empty()) {
    writer.emplace(o.log);
  }
  io::CanSocket bus;
  std::unique_ptr<hal::mock::SimulatedDrives> sim;
  if (o.can == "sim") {
    auto [master, drives] = io::CanSocket::pair("sim");
    bus = std::move(master);
    sim = std::make_unique<hal::mock::SimulatedDrives>(
        std::move(drives), std::vector<int>{cfg.nodes[0], cfg.nodes[1], cfg.nodes[2]}, o.seed);
    for (const SimFault& f : faults) {
      if (f.node != cfg.nodes[0] && f.node != cfg.nodes[1] && f.node != cfg.nodes[2]) {
        throw io::InputError("--sim-fault: node " + std::to_string(f.node) + " is not one of --nodes " + o.nodes);
      }
      const auto syncs = static_cast<std::uint64_t>(std::llround(f.at_s * o.rate));
      switch (f.kind) {
        case SimFault::Kind::fault:
          sim->inject_fault(f.node, syncs, 0x2310);
          break;
        case SimFault::Kind::silent:
          sim->silence(f.node, syncs);
          break;
        case SimFault::Kind::no_csp:
          sim->disable_csp(f.node);
          break;
      }
    }
    std::fprintf(stderr, "stage: simulated CiA 402 drives at nodes %s on a local bus (seed %llu)\n", o.nodes.c_str(),
                 static_cast<unsigned long long>(o.seed));
  } else {
    bus = io::CanSocket::open(o.can);
    std::fprintf(stderr, "stage: SocketCAN interface %s, nodes %s\n", o.can.c_str(), o.nodes.c_str());
  }
  if (writer) {
    bus.set_log(&*writer);
  }
  hal::RealClock clock;
  hal::canopen::CanopenStage stage(bus, clock, cfg);

  g_stop.store(false);
  std::signal(SIGINT, on_stage_signal);
  std::signal(SIGTERM, on_stage_signal);

  if (!stage.configure().is_ok() || !stage.activate().is_ok()) {
    std::fprintf(stderr, "tissue-scan: error: stage bring-up failed: %s\n", stage.fault_text().c_str());
    stage.finalize();
    return kExitFailure;
  }
  std::fprintf(stderr, "stage: running %s for %.1f s, SYNC at %.0f Hz\n", motion.describe().c_str(), o.seconds, o.rate);

  const std::int64_t period = rates::period_from_hz(o.rate);
  const auto cycles = static_cast<std::int64_t>(std::llround(o.seconds * o.rate));
  std::array<AxisError, 3> err{};
  std::string fault;
  std::uint64_t overruns = 0, cycle_errors = 0;
  Vec3 previous = Vec3::Zero();
  std::vector<double> reply_us;
  reply_us.reserve(static_cast<std::size_t>(cycles) + 1);
  const bool tty = isatty(STDERR_FILENO) != 0;
  const std::int64_t t_start = clock.now_ns();
  std::int64_t next = t_start;
  std::int64_t k = 0;
  for (; k <= cycles && !g_stop.load(); ++k) {
    const double t = static_cast<double>(k) / o.rate;
    const Vec3 target = motion.pose(t).translation();
    const Status s = stage.command_position(target);
    if (s.code() == StatusCode::deactivate) {
      fault = stage.fault_text().empty() ? std::string(s.reason()) : stage.fault_text();
      break;
    }
    if (!s.is_ok()) {
      ++cycle_errors;
    }
    if (stage.last_reply_ns() >= 0) {
      reply_us.push_back(static_cast<double>(stage.last_reply_ns()) * 1e-3);
    }
    hal::StageState st;
    if (stage.read(st).is_ok() && k > 0 && stage.last_reply_ns() >= 0) {
      // CSP: the sample at SYNC k is the position reached for the target of SYNC k-1 (a cycle
      // whose TPDOs came late is not a sample).
      for (int a = 0; a < 3; ++a) {
        auto& e = err[static_cast<std::size_t>(a)];
        const double d = st.position_m[a] - previous[a];
        e.sum_sq += d * d;
        e.max_abs = std::max(e.max_abs, std::abs(d));
        e.cmd_min = std::min(e.cmd_min, previous[a]);
        e.cmd_max = std::max(e.cmd_max, previous[a]);
        ++e.n;
      }
    }
    previous = target;
    if (tty && k % static_cast<std::int64_t>(std::max(1.0, o.rate / 4)) == 0) {
      std::fprintf(stderr, "\rstage: %5.1f / %.1f s  position (%+.3f, %+.3f, %+.3f) mm", t, o.seconds,
                   st.position_m.x() * 1e3, st.position_m.y() * 1e3, st.position_m.z() * 1e3);
    }
    // Next slot on the fixed grid; slots already past are skipped (counted), never caught up with
    // a burst, and the profile time stays the wall time of the slot.
    next += period;
    if (const std::int64_t late = clock.now_ns() - next; late > 0) {
      const std::int64_t skipped = late / period + 1;
      overruns += static_cast<std::uint64_t>(skipped);
      k += skipped;
      next += skipped * period;
    }
    clock.sleep_until_ns(next);
  }
  if (tty) {
    std::fputc('\n', stderr);
  }
  const double elapsed_s = static_cast<double>(clock.now_ns() - t_start) * 1e-9;
  const bool interrupted = g_stop.load() && fault.empty();
  const Status down = stage.deactivate();
  stage.finalize();
  if (!down.is_ok() && fault.empty()) {
    std::fprintf(stderr, "stage: bring-down: %.*s\n", static_cast<int>(down.reason().size()), down.reason().data());
  }

  // Report.
  const double quantum_mm = 1.0 / o.counts_per_mm;
  std::sort(reply_us.begin(), reply_us.end());
  auto percentile = [&](double q) {
    return reply_us.empty() ? 0.0 : reply_us[static_cast<std::size_t>(q * static_cast<double>(reply_us.size() - 1))];
  };
  const auto sent = static_cast<long long>(stage.cycles());
  std::fprintf(stderr, "\nstage: %s, %lld SYNC cycles in %.2f s (%.1f Hz measured, %llu slots skipped)\n",
               motion.describe().c_str(), sent, elapsed_s, elapsed_s > 0 ? static_cast<double>(sent) / elapsed_s : 0.0,
               static_cast<unsigned long long>(overruns));
  std::fprintf(stderr,
               "  axis  node  mode                          commanded p-p   RMS error    max error   late TPDOs\n");
  nlohmann::json axes = nlohmann::json::array();
  for (std::size_t a = 0; a < 3; ++a) {
    const auto& e = err[a];
    const auto& ax = stage.axes()[a];
    const double rms = e.n > 0 ? std::sqrt(e.sum_sq / static_cast<double>(e.n)) * 1e3 : 0.0;
    const double pp = e.n > 0 ? (e.cmd_max - e.cmd_min) * 1e3 : 0.0;
    std::fprintf(stderr, "  %c     %3d   %-28s  %9.3f mm  %8.4f mm  %8.4f mm  %8llu\n", static_cast<char>('x' + a),
                 ax.node, mode_name(ax.mode), pp, rms, e.max_abs * 1e3, static_cast<unsigned long long>(ax.late_tpdos));
    axes.push_back({{"axis", std::string(1, static_cast<char>('x' + a))},
                    {"node", ax.node},
                    {"device", ax.device_name},
                    {"mode", ax.mode == io::canopen::Mode::cyclic_synchronous_position ? "csp" : "pp"},
                    {"commanded_peak_to_peak_mm", pp},
                    {"rms_error_mm", rms},
                    {"max_error_mm", e.max_abs * 1e3},
                    {"late_tpdos", ax.late_tpdos},
                    {"faults", ax.faults}});
  }
  std::fprintf(stderr, "  SYNC to last TPDO1: median %.0f us, p99 %.0f us, max %.0f us\n", percentile(0.5),
               percentile(0.99), percentile(1.0));
  std::fprintf(stderr, "  position quantum %.4f mm (%g counts/mm)%s%s\n", quantum_mm, o.counts_per_mm,
               o.log.empty() ? "" : "; CAN log: ", o.log.c_str());
  if (!fault.empty()) {
    std::fprintf(stderr, "stage: FAULT: %s\n", fault.c_str());
  } else if (interrupted) {
    std::fprintf(stderr, "stage: interrupted; drives brought down\n");
  }
  if (o.json) {
    io::emit_json_object(
        {{"motion", hal::to_string(spec.kind)},
         {"axis", o.axis},
         {"seconds", o.seconds},
         {"can", o.can},
         {"rate_hz", o.rate},
         {"cycles", stage.cycles()},
         {"elapsed_s", elapsed_s},
         {"overruns", overruns},
         {"cycle_errors", cycle_errors},
         {"quantum_mm", quantum_mm},
         {"reply_us", {{"median", percentile(0.5)}, {"p99", percentile(0.99)}, {"max", percentile(1.0)}}},
         {"axes", axes},
         {"fault", fault.empty() ? nlohmann::json(nullptr) : nlohmann::json(fault)},
         {"interrupted", interrupted},
         {"log", o.log.empty() ? nlohmann::json(nullptr) : nlohmann::json(o.log)}});
  }
  if (!fault.empty()) {
    return kExitFailure;
  }
  return interrupted ? 130 : kExitOk;
}

}  // namespace

Subcommand stage_subcommand() {
  return {
      "stage", "Run a motion profile on the 3-axis CANopen platform (simulated drives by default)",
      [](CLI::App& sub) -> Action {
        auto o = std::make_shared<Options>();
        sub.add_option("--motion", o->motion, "profile1 | profile2 | profile3 | free-form | static")
            ->required()
            ->check(parses_as("MOTION", parse_stage_motion));
        sub.add_option("--axis", o->axis, "Axis of the profiles (xyz: on all three at once, seeded shares and phases)")
            ->check(CLI::IsMember({"x", "y", "z", "xyz"}))
            ->capture_default_str();
        sub.add_option("--seconds", o->seconds, "Duration of the profile")
            ->check(CLI::Range(0.0, 86400.0))
            ->capture_default_str();
        sub.add_option("--can", o->can, "SocketCAN interface (can0, vcan0) or 'sim' for the simulated drives")
            ->capture_default_str();
        sub.add_option("--nodes", o->nodes, "Node ids of the x, y and z drives")
            ->check(parses_as("IDS", parse_nodes))
            ->capture_default_str();
        sub.add_option("--rate", o->rate, "SYNC rate in Hz")->check(CLI::Range(1.0, 1000.0))->capture_default_str();
        sub.add_option("--counts-per-mm", o->counts_per_mm, "Position scale of the drives")
            ->check(CLI::PositiveNumber)
            ->capture_default_str();
        sub.add_option("--log", o->log, "Write the bus traffic as a candump log to FILE");
        sub.add_option("--seed", o->seed, "Seed of free-form motion and of the simulated drives")
            ->capture_default_str();
        sub.add_option("--sim-fault", o->sim_fault,
                       "Faults of the simulated drives: fault=NODE@S, silent=NODE[@S], no-csp=NODE (comma separated)")
            ->check(parses_as("SPEC", parse_sim_faults));
        sub.add_flag("--json", o->json, "Print the result as one JSON object on stdout");
        return [o] { return run(*o); };
      }};
}

}  // namespace ts::app
