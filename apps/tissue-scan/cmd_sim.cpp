// `tissue-scan sim render`: render the bench world as the controller's endoscope sees it, with its
// ground truth, so a person can look at it: stereo PNGs, ground-truth disparity (PFM), labels and
// the tissue and marker poses (CSV). `tissue-scan sim drives`: the simulated CiA 402 drives on a
// SocketCAN interface.
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>
#include <vector>

#include "cli.hpp"
#include "ts/hal/mock/bench_world.hpp"
#include "ts/hal/mock/simulated_drives.hpp"
#include "ts/hal/motion.hpp"
#include "ts/io/can.hpp"
#include "ts/io/canopen.hpp"
#include "ts/io/errors.hpp"
#include "ts/io/image_files.hpp"
#include "ts/io/json_output.hpp"

namespace ts::app {

void ensure_output_dir(const std::string& dir) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec || !std::filesystem::is_directory(dir)) {
    throw io::InputError("-o '" + dir + "': cannot create the output directory (" +
                         (ec ? ec.message() : std::string("a file of that name exists")) + ")");
  }
}

namespace {

struct RenderOptions {
  std::string motion;
  std::string axis = "x";
  double seconds = 2.0;
  double fps = 25.0;
  std::uint64_t seed = 1;
  std::string texture;
  std::string out;
  bool json = false;
};

std::string pose_csv(const Pose& T) {
  const Eigen::Quaterniond q(T.linear());
  char b[200];
  std::snprintf(b, sizeof b, "%.9f,%.9f,%.9f,%.9f,%.9f,%.9f,%.9f", T.translation().x(), T.translation().y(),
                T.translation().z(), q.x(), q.y(), q.z(), q.w());
  return b;
}

std::string numbered(const std::string& dir, const char* stem, long long k, const char* ext) {
  char b[64];
  std::snprintf(b, sizeof b, "%s_%04lld.%s", stem, k, ext);
  return (std::filesystem::path(dir) / b).string();
}

int run_render(const RenderOptions& o) {
  hal::mock::BenchConfig cfg;
  cfg.motion = {hal::parse_motion_kind(o.motion), hal::parse_axis(o.axis), o.seed};
  cfg.seed = o.seed;
  cfg.texture = o.texture;
  cfg.camera_rate_hz = o.fps;
  ensure_output_dir(o.out);
  hal::mock::BenchWorld world(cfg);
  const std::string csv_path = (std::filesystem::path(o.out) / "poses.csv").string();
  std::ofstream csv(csv_path);
  if (!csv) {
    throw io::InputError("cannot write '" + csv_path + "'");
  }
  csv << "# tissue-scan sim render: " << world.motion().describe() << ", seed " << o.seed << ", " << o.fps
      << " fps\n# poses in the left camera frame C (metres, quaternion x y z w): C_T_T tissue, C_T_M marker\n"
      << "frame,t_s,capture_ns,tissue_tx,tissue_ty,tissue_tz,tissue_qx,tissue_qy,tissue_qz,tissue_qw,"
      << "marker_tx,marker_ty,marker_tz,marker_qx,marker_qy,marker_qz,marker_qw\n";
  const auto frames = static_cast<long long>(std::floor(o.seconds * o.fps + 1e-9)) + 1;
  const bool tty = isatty(STDERR_FILENO) != 0;
  std::fprintf(stderr, "sim render: %s, %lld frames at %.1f fps into %s\n", world.motion().describe().c_str(), frames,
               o.fps, o.out.c_str());
  hal::mock::RenderedPair pair;
  double total_ms = 0.0, worst_ms = 0.0, raster_ms = 0.0, shade_ms = 0.0, post_ms = 0.0;
  for (long long k = 0; k < frames; ++k) {
    const double t = static_cast<double>(k) / o.fps;
    world.render(t, static_cast<std::uint64_t>(k), pair);
    total_ms += world.renderer().times().total_ms;
    raster_ms += world.renderer().times().raster_ms;
    shade_ms += world.renderer().times().shade_ms;
    post_ms += world.renderer().times().post_ms;
    worst_ms = std::max(worst_ms, world.renderer().times().total_ms);
    io::write_image(numbered(o.out, "left", k, "png"), pair.left);
    io::write_image(numbered(o.out, "right", k, "png"), pair.right);
    io::write_image(numbered(o.out, "labels", k, "png"), pair.labels_left);
    io::write_pfm(numbered(o.out, "disparity", k, "pfm"), io::float_view_of(pair.disparity_left_px));
    const auto scene = world.scene(t);
    csv << k << ',' << t << ',' << static_cast<long long>(std::llround(t * 1e9)) << ',' << pose_csv(scene.C_T_T) << ','
        << pose_csv(scene.C_T_M) << '\n';
    csv.flush();
    if (tty) {
      std::fprintf(stderr, "\rsim render: frame %lld/%lld", k + 1, frames);
    }
  }
  if (tty) {
    std::fputc('\n', stderr);
  }
  if (!csv) {
    throw io::InputError("cannot write '" + csv_path + "' (disk full?)");
  }
  const double mean_ms = total_ms / static_cast<double>(frames);
  std::fprintf(
      stderr,
      "sim render: %lld stereo pairs, render %.1f ms per pair (worst %.1f ms; raster %.1f, shade %.1f, blur + noise + "
      "ground truth %.1f); files: left_/right_NNNN.png, "
      "disparity_NNNN.pfm (ground truth, px), labels_NNNN.png (0 background, 1 tissue, 2 probe, 3 marker, 4 "
      "shaft, 5 platform), poses.csv\n",
      frames, mean_ms, worst_ms, raster_ms / static_cast<double>(frames), shade_ms / static_cast<double>(frames),
      post_ms / static_cast<double>(frames));
  if (o.json) {
    io::emit_json_object({{"frames", frames},
                          {"fps", o.fps},
                          {"motion", hal::to_string(cfg.motion.kind)},
                          {"seed", o.seed},
                          {"render_ms_mean", mean_ms},
                          {"render_ms_worst", worst_ms},
                          {"output", o.out}});
  }
  return kExitOk;
}

struct DrivesOptions {
  std::string can;
  std::string nodes = "1,2,3";
  std::uint64_t seed = 1;
  double seconds = 0.0;
};

std::atomic<bool> g_drives_stop{false};
extern "C" void on_drives_signal(int /*sig*/) { g_drives_stop.store(true); }

/// The simulated CiA 402 drives on a real SocketCAN interface (vcan0, can0), so the master
/// (`tissue-scan stage --can vcan0`) can be tried against them with candump watching.
int run_drives(const DrivesOptions& o) {
  const std::vector<int> nodes = parse_node_ids(o.nodes, "--nodes");
  io::CanSocket bus = io::CanSocket::open(o.can);
  hal::mock::SimulatedDrives drives(std::move(bus), nodes, o.seed);
  std::fprintf(stderr, "sim drives: simulated CiA 402 drives at nodes %s on %s (seed %llu); Ctrl-C to stop\n",
               o.nodes.c_str(), o.can.c_str(), static_cast<unsigned long long>(o.seed));
  g_drives_stop.store(false);
  std::signal(SIGINT, on_drives_signal);
  std::signal(SIGTERM, on_drives_signal);
  const auto until = std::chrono::steady_clock::now() + std::chrono::duration<double>(o.seconds);
  while (!g_drives_stop.load() && (o.seconds <= 0.0 || std::chrono::steady_clock::now() < until)) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  for (const int n : nodes) {
    const auto s = drives.snapshot(n);
    std::fprintf(stderr, "sim drives: node %d: NMT %s, %s, position %d counts, %llu SYNCs\n", n,
                 io::canopen::to_string(static_cast<io::canopen::NmtState>(s.nmt_state)).c_str(),
                 io::canopen::to_string(io::canopen::drive_state(s.statusword)).c_str(), s.position,
                 static_cast<unsigned long long>(s.syncs));
  }
  return kExitOk;
}

}  // namespace

Subcommand sim_subcommand() {
  return {
      "sim",
      "The bench world: what the simulated endoscope sees (sim render), the tissue tracker on it (sim track), "
      "simulated drives on a bus (sim drives)",
      [](CLI::App& sub) -> Action {
        sub.require_subcommand(1);
        CLI::App* render = sub.add_subcommand("render", "Render stereo frames, ground-truth disparity and poses");
        auto o = std::make_shared<RenderOptions>();
        render->add_option("--motion", o->motion, "static | profile1 | profile2 | profile3 | free-form | in-hand")
            ->required()
            ->check(parses_as("MOTION", hal::parse_motion_kind));
        render
            ->add_option("--axis", o->axis,
                         "Axis of the profiles (xyz: on all three at once, seeded shares and phases)")
            ->check(CLI::IsMember({"x", "y", "z", "xyz"}))
            ->capture_default_str();
        render->add_option("--seconds", o->seconds, "Duration")->check(CLI::Range(0.0, 3600.0))->capture_default_str();
        render->add_option("--fps", o->fps, "Frame rate")->check(CLI::Range(0.1, 1000.0))->capture_default_str();
        render->add_option("--seed", o->seed, "Seed of the motion, the sensor noise and the platform texture")
            ->capture_default_str();
        render->add_option("--texture", o->texture, "Phantom texture image (default: the in-vivo frame)");
        render->add_option("-o,--output", o->out, "Output directory (created if missing)")->required();
        render->add_flag("--json", o->json, "Print a summary as one JSON object on stdout");

        CLI::App* drives =
            sub.add_subcommand("drives", "Run the simulated CiA 402 drives on a SocketCAN interface (until Ctrl-C)");
        auto d = std::make_shared<DrivesOptions>();
        drives->add_option("--can", d->can, "SocketCAN interface (vcan0, can0)")->required();
        drives->add_option("--nodes", d->nodes, "Node ids of the drives")
            ->check(parses_as("IDS", [](const std::string& t) { return parse_node_ids(t, "--nodes"); }))
            ->capture_default_str();
        drives->add_option("--seed", d->seed, "Seed of the drives' start positions")->capture_default_str();
        drives->add_option("--seconds", d->seconds, "Stop after this many seconds (0 = until interrupted)")
            ->check(CLI::NonNegativeNumber);
        const Action track = add_sim_track(sub);
        return [o, d, drives, track] {
          if (drives->parsed()) return run_drives(*d);
          const int rc = track();
          return rc >= 0 ? rc : run_render(*o);
        };
      }};
}

}  // namespace ts::app
