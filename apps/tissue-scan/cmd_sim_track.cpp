// `tissue-scan sim track`: the tissue tracker (paper Fig. 3) on the bench world, scored against the
// tissue's true motion. Frames at the tissue loop's rate; the point cloud from ELAS on the rendered
// pair (the controller's pipeline) or from the renderer's exact depth; optionally an instrument
// tip sweeping across the tissue. Writes track.csv and overlays in the paper's colours (active
// ROIs blue, stopped red, re-initialised green), prints a summary table (or --json).
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <opencv2/imgproc.hpp>
#include <string>
#include <vector>

#include "cli.hpp"
#include "stereo_options.hpp"
#include "ts/control/tissue_tracker.hpp"
#include "ts/core/rates.hpp"
#include "ts/hal/mock/bench_world.hpp"
#include "ts/hal/motion.hpp"
#include "ts/io/csv.hpp"
#include "ts/io/errors.hpp"
#include "ts/io/image_files.hpp"
#include "ts/io/json_output.hpp"
#include "ts/kernels/color.hpp"
#include "ts/kernels/geometry/cloud.hpp"
#include "ts/kernels/stereo/elas.hpp"
#include "vision_pipeline.hpp"

namespace ts::app {

struct SimTrackOptions {
  std::string motion = "free-form";
  std::string axis = "x";
  double seconds = 6.0;
  double rate_hz = rates::kTissue.rate_hz;
  std::uint64_t seed = 1;
  std::string depth = "elas";
  bool occlude = false;
  int every = 1;
  std::string out;
  bool json = false;
};

namespace {

struct Percentiles {
  double median = 0, p95 = 0, max = 0;
};
Percentiles percentiles(std::vector<double> v) {
  if (v.empty()) return {};
  std::sort(v.begin(), v.end());
  auto at = [&](double q) {
    return v[std::min(v.size() - 1, static_cast<std::size_t>(q * static_cast<double>(v.size())))];
  };
  return {at(0.5), at(0.95), v.back()};
}

void draw_overlay(cv::Mat& img, const control::TissueTracker& tracker, const control::TissueEstimate& e, double err_mm,
                  double err_deg, double t) {
  for (const auto& r : tracker.rois()) {
    const cv::Scalar colour = r.state == control::RoiState::active    ? cv::Scalar(255, 80, 0)
                              : r.state == control::RoiState::stopped ? cv::Scalar(0, 0, 255)
                                                                      : cv::Scalar(0, 220, 0);
    cv::rectangle(img, cv::Rect2f(r.box.x, r.box.y, r.box.w, r.box.h), colour, 2);
  }
  char line[200];
  std::snprintf(line, sizeof line, "t %.2f s  %s  active %d stopped %d reinit %d", t, control::to_string(e.state),
                e.active, e.stopped, e.reinitialised);
  cv::putText(img, line, {10, 22}, cv::FONT_HERSHEY_SIMPLEX, 0.55, cv::Scalar(255, 255, 255), 2);
  if (e.T_now_init) {
    std::snprintf(line, sizeof line, "pose error %.3f mm  %.3f deg  step %.1f ms", err_mm, err_deg, e.step_ms);
  } else {
    std::snprintf(line, sizeof line, "no pose: %s", e.reason.c_str());
  }
  cv::putText(img, line, {10, 46}, cv::FONT_HERSHEY_SIMPLEX, 0.55, cv::Scalar(255, 255, 255), 2);
}

int run_sim_track(const SimTrackOptions& o) {
  hal::mock::BenchConfig cfg;
  cfg.motion = {hal::parse_motion_kind(o.motion), hal::parse_axis(o.axis), o.seed};
  cfg.seed = o.seed;
  ensure_output_dir(o.out);
  hal::mock::BenchWorld world(cfg);
  // The instrument tip: a bench scene fault crossing the image during the middle third of the run,
  // drawn in both views at its disparity and in the exact depth.
  if (o.occlude) world.schedule({hal::mock::SceneFaultKind::instrument, o.seconds / 3.0, o.seconds / 3.0});
  const auto& cam = cfg.rig.camera;
  const int w = cfg.rig.width_px, h = cfg.rig.height_px;
  const std::string csv_path = (std::filesystem::path(o.out) / "track.csv").string();
  std::ofstream csv(csv_path);
  if (!csv) throw io::InputError("cannot write '" + csv_path + "'");
  csv << "# tissue-scan sim track: " << world.motion().describe() << ", seed " << o.seed << ", " << o.rate_hz
      << " Hz, depth " << o.depth << (o.occlude ? ", occluder" : "") << "\n"
      << "frame,t_s,state,active,stopped,reinitialised,inliers,rms_mm,err_mm,err_deg,step_ms,reason\n";

  kernels::stereo::Elas elas(elas_params_of(ElasOptions{kScanElasPreset, kScanMaxDisparity}), w, h);
  Image<std::uint8_t> gl(w, h), gr(w, h);
  Image<float> disparity(w, h), cloud(w, h, 3);
  hal::mock::RenderedPair pair;
  control::TissueTracker tracker(cam);
  const auto frames = static_cast<long long>(std::floor(o.seconds * o.rate_hz + 1e-9)) + 1;
  const bool tty = isatty(STDERR_FILENO) != 0;
  std::fprintf(stderr, "sim track: %s, %lld frames at %.1f Hz, depth %s%s, into %s\n",
               world.motion().describe().c_str(), frames, o.rate_hz, o.depth.c_str(), o.occlude ? ", occluder" : "",
               o.out.c_str());
  std::vector<double> err_mm, err_deg, step_ms;
  long long n_tracking = 0, n_degraded = 0, n_lost = 0, stops = 0, reinits = 0;
  double active_sum = 0.0;
  std::vector<control::RoiState> previous;
  const Pose C_T_T0 = world.tissue_pose(0.0);
  for (long long k = 0; k < frames; ++k) {
    const double t = static_cast<double>(k) / o.rate_hz;
    world.render(t, static_cast<std::uint64_t>(k), pair);
    const ImageView<const std::uint8_t> left(pair.left.data, w, h, static_cast<std::ptrdiff_t>(pair.left.step), 3);
    if (o.depth == "elas") {
      kernels::bgr_to_gray(left, gl.view());
      kernels::bgr_to_gray(
          ImageView<const std::uint8_t>(pair.right.data, w, h, static_cast<std::ptrdiff_t>(pair.right.step), 3),
          gr.view());
      const Status s = elas.compute(gl.cview(), gr.cview(), disparity.view());
      if (!s.is_ok())
        throw io::InputError(std::string("ELAS failed on frame ") + std::to_string(k) + ": " + std::string(s.reason()));
      kernels::reproject(disparity.cview(), cam, cloud.view());
    } else {
      kernels::reproject(io::float_view_of(pair.disparity_left_px), cam, cloud.view());
    }
    const control::TissueEstimate e = k == 0 ? tracker.init(left, cloud.cview()) : tracker.update(left, cloud.cview());
    if (k == 0 && !e.T_now_init) {
      throw io::InputError("sim track: the tracker could not start on the first frame: " + e.reason);
    }
    double em = -1.0, ed = -1.0;
    if (e.T_now_init) {
      const auto pe = pose_error(world.tissue_pose(t) * C_T_T0.inverse(), *e.T_now_init);
      em = m_to_mm(pe.translation_m);
      ed = rad_to_deg(pe.rotation_rad);
      err_mm.push_back(em);
      err_deg.push_back(ed);
    }
    if (k > 0) step_ms.push_back(e.step_ms);
    n_tracking += e.state == control::TrackState::tracking ? 1 : 0;
    n_degraded += e.state == control::TrackState::degraded ? 1 : 0;
    n_lost += e.state == control::TrackState::lost ? 1 : 0;
    reinits += e.reinitialised;
    active_sum += e.active;
    const auto& rois = tracker.rois();
    for (std::size_t i = 0; i < rois.size() && i < previous.size(); ++i) {
      stops += rois[i].state == control::RoiState::stopped && previous[i] != control::RoiState::stopped ? 1 : 0;
    }
    previous.clear();
    for (const auto& r : rois) previous.push_back(r.state);
    char row[256];
    std::snprintf(row, sizeof row, "%lld,%.4f,%s,%d,%d,%d,%d,%.4f,%.4f,%.4f,%.3f,", k, t, control::to_string(e.state),
                  e.active, e.stopped, e.reinitialised, e.inliers, m_to_mm(e.rms_m), em, ed, e.step_ms);
    csv << row << io::csv_field(e.reason) << '\n';
    csv.flush();
    if (k % o.every == 0) {
      cv::Mat view = pair.left.clone();
      draw_overlay(view, tracker, e, em, ed, t);
      char name[64];
      std::snprintf(name, sizeof name, "track_%04lld.png", k);
      io::write_image((std::filesystem::path(o.out) / name).string(), view);
    }
    if (tty) std::fprintf(stderr, "\rsim track: frame %lld/%lld", k + 1, frames);
  }
  if (tty) std::fputc('\n', stderr);
  if (!csv) throw io::InputError("cannot write '" + csv_path + "' (disk full?)");
  const auto em = percentiles(err_mm), ed = percentiles(err_deg), st = percentiles(step_ms);
  const double active_mean = active_sum / static_cast<double>(frames);
  if (o.json) {
    io::emit_json_object({{"frames", frames},
                          {"rate_hz", o.rate_hz},
                          {"motion", hal::to_string(cfg.motion.kind)},
                          {"seed", o.seed},
                          {"depth", o.depth},
                          {"occluder", o.occlude},
                          {"states", {{"tracking", n_tracking}, {"degraded", n_degraded}, {"lost", n_lost}}},
                          {"err_mm", {{"median", em.median}, {"p95", em.p95}, {"max", em.max}}},
                          {"err_deg", {{"median", ed.median}, {"p95", ed.p95}, {"max", ed.max}}},
                          {"step_ms", {{"median", st.median}, {"p95", st.p95}, {"max", st.max}}},
                          {"active_mean", active_mean},
                          {"stops", stops},
                          {"reinitialisations", reinits},
                          {"output", o.out}});
  } else {
    std::printf("sim track: %s, %lld frames at %.1f Hz, depth %s%s\n", world.motion().describe().c_str(), frames,
                o.rate_hz, o.depth.c_str(), o.occlude ? ", occluder" : "");
    std::printf("  %-16s tracking %lld, degraded %lld, lost %lld\n", "states", n_tracking, n_degraded, n_lost);
    std::printf("  %-16s median %.3f  p95 %.3f  max %.3f\n", "pose error mm", em.median, em.p95, em.max);
    std::printf("  %-16s median %.3f  p95 %.3f  max %.3f\n", "pose error deg", ed.median, ed.p95, ed.max);
    std::printf("  %-16s median %.2f  p95 %.2f  max %.2f\n", "step ms", st.median, st.p95, st.max);
    std::printf("  %-16s %.1f active on average, %lld stops, %lld re-initialisations\n", "ROIs", active_mean, stops,
                reinits);
    std::printf("  files: %s/track.csv, track_NNNN.png (ROIs: active blue, stopped red, re-initialised green)\n",
                o.out.c_str());
  }
  return kExitOk;
}

}  // namespace

Action add_sim_track(CLI::App& sim) {
  CLI::App* track =
      sim.add_subcommand("track", "Run the tissue tracker on the bench world and score it against the truth");
  auto o = std::make_shared<SimTrackOptions>();
  track->add_option("--motion", o->motion, "static | profile1 | profile2 | profile3 | free-form | in-hand")
      ->check(parses_as("MOTION", hal::parse_motion_kind))
      ->capture_default_str();
  track->add_option("--axis", o->axis, "Axis of the profiles (xyz: on all three at once, seeded shares and phases)")
      ->check(CLI::IsMember({"x", "y", "z", "xyz"}))
      ->capture_default_str();
  track->add_option("--seconds", o->seconds, "Duration")->check(CLI::Range(0.0, 3600.0))->capture_default_str();
  track->add_option("--rate", o->rate_hz, "Tracking rate in Hz (the tissue loop's)")
      ->check(CLI::Range(1.0, 100.0))
      ->capture_default_str();
  track->add_option("--seed", o->seed, "Seed of the motion and the sensor noise")->capture_default_str();
  track->add_option("--depth", o->depth, "Point cloud from ELAS on the rendered pair, or the renderer's exact depth")
      ->check(CLI::IsMember({"elas", "truth"}))
      ->capture_default_str();
  track->add_flag("--occlude", o->occlude, "An instrument tip sweeps across the tissue during the middle third");
  track->add_option("--every", o->every, "Write an overlay PNG every N frames")
      ->check(CLI::Range(1, 100000))
      ->capture_default_str();
  track->add_option("-o,--output", o->out, "Output directory (created if missing)")->required();
  track->add_flag("--json", o->json, "Print the summary as one JSON object on stdout");
  return [o, track]() -> int { return track->parsed() ? run_sim_track(*o) : -1; };
}

}  // namespace ts::app
