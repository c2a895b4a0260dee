// `tissue-scan calibrate hand-eye [--hal mock|qla] [--poses N] [--seed S] [--trials K] [--method shah|kinematic]
// [-o FILE.yaml] [--json]`: collects (B_T_E, C_T_M) pairs by moving the arm through a spread of poses
// and watching the probe's marker with the project's detector, solves Shah's hand-eye problem
// (leaving out poses that do not fit), refines it with the arm's joint offsets (kinematic, the
// default; control::refine_kinematics) and writes the result.
//
// The mock: the bench world renders the probe where the simulated arm holds it, C_T_M = C_T_B *
// B_T_E_true(q) * E_T_M, with the arm's true kinematics carrying seeded model errors the controller
// is not told (joint offsets up to +-0.5 deg, insertion offset up to +-1 mm, shaft and wrist link
// length errors); the controller uses the nominal kinematics. The errors reported are against the
// simulator's C_T_B and E_T_M. The collection moves the mock arm's joints to each target exactly
// (the servo loop is not in this calibration). --hal qla drives the arm through its boards
// (wire_hand_eye.cpp): against `board-emulator --lockstep` with the bench camera on the emulator's
// arm (errors against its truth), or on real boards with the endoscope (--stereo, --calib).
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <nlohmann/json.hpp>
#include <opencv2/imgproc.hpp>
#include <string>
#include <vector>

#include <unistd.h>
#include "cli.hpp"
#include "endoscope.hpp"
#include "sim_arm.hpp"
#include "ts/control/hand_eye.hpp"
#include "ts/control/marker_tracker.hpp"
#include "ts/control/psm_kinematics.hpp"
#include "ts/hal/mock/bench_world.hpp"
#include "ts/hal/sources/stereo_sources.hpp"
#include "ts/io/errors.hpp"
#include "ts/io/hand_eye_file.hpp"
#include "ts/io/json_output.hpp"
#include "ts/io/probe_file.hpp"
#include "ts/io/scan_record.hpp"
#include "ts/kernels/dispatch.hpp"
#include "wire_hand_eye.hpp"

namespace ts::app {
namespace {

struct CalibrateOptions {
  ArmLinkOptions link;
  std::string stereo, calib, calib_units = "mm";
  bool rectified = false;
  int poses = 15;
  std::uint64_t seed = 1;
  int trials = 1;
  bool model_errors = true;
  std::string out;
  bool json = false;
  std::string tool;
  std::string kinematics;
  std::string method = "kinematic";
};

// A number for a message: 3 significant digits (0.42, 12.3, 120).
std::string num(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.3g", v);
  return buf;
}

double median(std::vector<double> v) {
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2), v.end());
  return v[v.size() / 2];
}

int run_calibrate(const CalibrateOptions& o) {
  const bool wire = o.link.hal == "qla";
  if (!wire && (!o.stereo.empty() || !o.calib.empty() || o.rectified)) {
    throw io::InputError(
        "calibrate hand-eye: --stereo, --calib and --rectified watch the real arm: give --hal qla --port udp:IP "
        "(the mock's camera is the bench world's)");
  }
  if (wire && o.trials != 1) {
    throw io::InputError("calibrate hand-eye: --trials " + std::to_string(o.trials) +
                         ": one arm, one collection over the wire (--trials repeats the mock with other seeds)");
  }
  if (wire && !o.model_errors) {
    throw io::InputError("calibrate hand-eye: --model-errors false: the arm behind the boards has the errors it has");
  }
  if (o.method == "kinematic" && o.poses < 6) {
    throw io::InputError("calibrate hand-eye: --poses " + std::to_string(o.poses) +
                         ": the kinematic calibration needs at least 6 poses (15 or more recommended); collect more "
                         "or use --method shah");
  }
  const control::PsmKinematics kinematics = load_kinematics(o.tool, o.kinematics);
  std::vector<MockHandEye> trials;
  for (int k = 0; k < o.trials; ++k) {
    const std::uint64_t seed = o.seed + static_cast<std::uint64_t>(k);
    if (wire) {
      WireHandEyeOptions wo;
      wo.link = o.link;
      wo.seed = seed;
      wo.poses = o.poses;
      wo.refine = o.method == "kinematic";
      wo.stereo = o.stereo;
      wo.calib = o.calib;
      wo.calib_units = o.calib_units;
      wo.rectified = o.rectified;
      trials.push_back(run_wire_hand_eye(wo, kinematics));
    } else {
      trials.push_back(run_mock_hand_eye(seed, o.poses, o.model_errors, kinematics, o.method == "kinematic"));
    }
    const auto& t = trials.back();
    if (!t.has_truth) {
      std::fprintf(stderr,
                   "calibrate hand-eye: %zu poses (%d visited, %d without the marker), residuals %.3f deg / %.3f mm\n",
                   t.collection.samples.size(), t.collection.visited, t.collection.unseen, t.solution.rms_rotation_deg,
                   t.solution.rms_translation_mm);
      continue;
    }
    std::fprintf(stderr,
                 "calibrate hand-eye: trial %d/%d (seed %llu): %zu poses (%d visited, %d without the marker), C_T_B "
                 "error %.3f deg / %.3f mm (Shah alone %.3f deg / %.3f mm)\n",
                 k + 1, o.trials, static_cast<unsigned long long>(seed), t.collection.samples.size(),
                 t.collection.visited, t.collection.unseen, rad_to_deg(t.C_T_B.rotation_rad),
                 m_to_mm(t.C_T_B.translation_m), rad_to_deg(t.shah_C_T_B.rotation_rad),
                 m_to_mm(t.shah_C_T_B.translation_m));
  }
  const auto& first = trials.front();
  std::vector<double> br, bt, mr, mt, sbr, sbt, obr, obt, omr, omt;
  for (const auto& t : trials) {
    if (!t.has_truth) {  // a real arm: no truth to compare with (null in the JSON)
      for (auto* v : {&br, &bt, &mr, &mt, &sbr, &sbt, &obr, &obt, &omr, &omt}) v->push_back(std::nan(""));
      continue;
    }
    br.push_back(rad_to_deg(t.C_T_B.rotation_rad));
    bt.push_back(m_to_mm(t.C_T_B.translation_m));
    mr.push_back(rad_to_deg(t.E_T_M.rotation_rad));
    mt.push_back(m_to_mm(t.E_T_M.translation_m));
    sbr.push_back(rad_to_deg(t.shah_C_T_B.rotation_rad));
    sbt.push_back(m_to_mm(t.shah_C_T_B.translation_m));
    obr.push_back(rad_to_deg(t.observable_C_T_B.rotation_rad));
    obt.push_back(m_to_mm(t.observable_C_T_B.translation_m));
    omr.push_back(rad_to_deg(t.observable_E_T_M.rotation_rad));
    omt.push_back(m_to_mm(t.observable_E_T_M.translation_m));
  }
  nlohmann::json corrections = nullptr;
  if (first.kinematic) {
    const auto& c = first.kinematic->corrections;
    const auto& sd = first.kinematic->sigma;
    nlohmann::json off = nlohmann::json::array(), sig = nlohmann::json::array();
    for (std::size_t i = 0; i < c.joint_offset.size(); ++i) {
      off.push_back(i == 2 ? m_to_mm(c.joint_offset[i]) : rad_to_deg(c.joint_offset[i]));
      sig.push_back(i == 2 ? m_to_mm(sd.joint_offset[i]) : rad_to_deg(sd.joint_offset[i]));
    }
    corrections = nlohmann::json{{"joint_offset", off},
                                 {"joint_offset_sigma", sig},
                                 {"units", "deg, insertion mm"},
                                 {"wrist_link_mm", m_to_mm(c.wrist_link_m)},
                                 {"wrist_link_sigma_mm", m_to_mm(sd.wrist_link_m)},
                                 {"iterations", first.kinematic->iterations}};
  }
  if (!o.out.empty()) {
    io::HandEyeFile f;
    f.C_T_B = first.solution.C_T_B;
    f.E_T_M = first.solution.E_T_M;
    f.poses = first.solution.poses;
    f.rms_rotation_deg = first.solution.rms_rotation_deg;
    f.rms_translation_mm = first.solution.rms_translation_mm;
    f.source = !wire ? "mock (seed " + std::to_string(o.seed) + ")"
               : o.stereo.empty()
                   ? "board emulator on " + o.link.port + " (bench camera, seed " + std::to_string(o.seed) + ")"
                   : "qla " + o.link.port + ", camera " + o.stereo;
    f.method = first.kinematic ? "shah+kinematic" : "shah";
    if (first.kinematic) {
      f.joint_offsets = first.kinematic->corrections.joint_offset;
      f.shaft_length_m = first.kinematic->corrections.shaft_length_m;
      f.wrist_link_m = first.kinematic->corrections.wrist_link_m;
    }
    io::write_hand_eye_file(o.out, f);
  }
  if (o.json) {
    nlohmann::json per = nlohmann::json::array();
    for (std::size_t k = 0; k < trials.size(); ++k) {
      per.push_back({{"seed", o.seed + k},
                     {"rotation_error_deg", br[k]},
                     {"translation_error_mm", bt[k]},
                     {"shah", {{"rotation_error_deg", sbr[k]}, {"translation_error_mm", sbt[k]}}},
                     {"observable", {{"rotation_error_deg", obr[k]}, {"translation_error_mm", obt[k]}}},
                     {"marker", {{"rotation_error_deg", mr[k]}, {"translation_error_mm", mt[k]}}}});
    }
    io::emit_json_object({{"hal", o.link.hal},
                          {"camera", o.stereo.empty() ? "bench" : o.stereo},
                          {"model_errors", o.model_errors},
                          {"poses", first.solution.poses},
                          {"visited", first.collection.visited},
                          {"unseen", first.collection.unseen},
                          {"trials", o.trials},
                          {"rotation_error_deg", median(br)},
                          {"translation_error_mm", median(bt)},
                          {"marker", {{"rotation_error_deg", median(mr)}, {"translation_error_mm", median(mt)}}},
                          {"method", o.method},
                          {"shah", {{"rotation_error_deg", median(sbr)}, {"translation_error_mm", median(sbt)}}},
                          {"observable",
                           {{"rotation_error_deg", median(obr)},
                            {"translation_error_mm", median(obt)},
                            {"marker", {{"rotation_error_deg", median(omr)}, {"translation_error_mm", median(omt)}}}}},
                          {"kinematics", corrections},
                          {"kept", first.kept.size()},
                          {"residuals",
                           {{"rms_rotation_deg", first.solution.rms_rotation_deg},
                            {"rms_translation_mm", first.solution.rms_translation_mm}}},
                          {"per_trial", per},
                          {"output", o.out}});
  } else {
    std::printf("hand-eye calibration (%s), --hal %s, %d poses, %d trial(s) from seed %llu\n",
                first.kinematic ? "Shah, then kinematic" : "Shah", o.link.hal.c_str(), o.poses, o.trials,
                static_cast<unsigned long long>(o.seed));
    if (first.has_truth) {
      std::printf("  %-22s median %.3f deg, %.3f mm (against the simulator's truth)\n", "C_T_B error", median(br),
                  median(bt));
      std::printf("  %-22s median %.3f deg, %.3f mm\n", "E_T_M error", median(mr), median(mt));
      std::printf("  %-22s median %.3f deg, %.3f mm\n", "Shah alone, C_T_B", median(sbr), median(sbt));
    } else {
      std::printf("  %-22s a real arm and camera: only the residuals below say how well the poses agree\n", "no truth");
    }
    if (first.kinematic && first.has_truth) {
      std::printf(
          "  %-22s median %.3f deg, %.3f mm (E_T_M %.3f deg, %.3f mm): the truth with the outer and wrist "
          "yaw offsets, which no camera observes, moved into it\n",
          "observable C_T_B error", median(obr), median(obt), median(omr), median(omt));
      const auto& c = first.kinematic->corrections;
      std::printf(
          "  %-22s outer pitch %+.3f, roll %+.3f, wrist pitch %+.3f deg; insertion %+.3f mm, wrist link %+.3f "
          "mm (seed %llu)\n",
          "joint offsets", rad_to_deg(c.joint_offset[1]), rad_to_deg(c.joint_offset[3]), rad_to_deg(c.joint_offset[4]),
          m_to_mm(c.joint_offset[2]), m_to_mm(c.wrist_link_m), static_cast<unsigned long long>(o.seed));
    }
    std::printf("  %-22s %.3f deg, %.3f mm RMS over the poses (seed %llu)\n", "residuals",
                first.solution.rms_rotation_deg, first.solution.rms_translation_mm,
                static_cast<unsigned long long>(o.seed));
    if (!o.out.empty()) std::printf("  written: %s\n", o.out.c_str());
  }
  return kExitOk;
}

struct PivotOptions {
  std::string hal = "mock";
  int poses = 20;
  std::uint64_t seed = 1;
  double tilt_deg = 25.0;
  std::string probe;
  std::string out;
  bool json = false;
  // The live pivot: the probe held by hand, watched by the endoscope.
  std::string stereo, calib, calib_units = "mm";
  bool rectified = false;
  double seconds = 120.0;
  double max_rms_mm = 1.0;
  std::string record;
  std::string snapshot;
  bool mock_only_given = false;  ///< --seed or --tilt on the command line
};

// The check a picture gives: on the last left image the marker was seen in, its axes (x red, y
// green, z blue, 10 mm), the pivot found (green cross) and the calibrated contact point carried by
// that image's marker pose (red circle: on the cross when the fit holds), with the figures.
void write_pivot_snapshot(const std::string& path, const PivotFit& fit) {
  if (fit.last_left.empty()) {
    throw io::InputError("calibrate pivot: --snapshot " + path + ": no image showed the marker");
  }
  const kernels::RectifiedCamera& cam = fit.camera;
  const Pose& C_T_M = fit.last_C_T_M;
  const control::PivotResult& res = fit.result;
  cv::Mat img = fit.last_left.clone();
  auto project = [&](const Vec3& p) {
    const double z = std::max(p.z(), 1e-6);
    const double f = static_cast<double>(cam.f_px), cx = static_cast<double>(cam.cx), cy = static_cast<double>(cam.cy);
    return cv::Point(static_cast<int>(std::lround(f * p.x() / z + cx)),
                     static_cast<int>(std::lround(f * p.y() / z + cy)));
  };
  const Vec3 o = C_T_M.translation();
  const cv::Scalar axis_colour[3] = {{0, 0, 255}, {0, 255, 0}, {255, 0, 0}};
  for (int k = 0; k < 3; ++k) {
    cv::line(img, project(o), project(o + 0.010 * C_T_M.linear().col(k)), axis_colour[k], 2, cv::LINE_AA);
  }
  cv::drawMarker(img, project(res.p_C), cv::Scalar(0, 255, 0), cv::MARKER_CROSS, 24, 2, cv::LINE_AA);
  cv::circle(img, project(C_T_M * res.p_M), 8, cv::Scalar(0, 0, 255), 2, cv::LINE_AA);
  char line[160];
  std::snprintf(line, sizeof line, "contact point (%.2f, %.2f, %.2f) mm in the marker frame", m_to_mm(res.p_M.x()),
                m_to_mm(res.p_M.y()), m_to_mm(res.p_M.z()));
  cv::putText(img, line, {10, 22}, cv::FONT_HERSHEY_SIMPLEX, 0.55, cv::Scalar(255, 255, 255), 2);
  std::snprintf(line, sizeof line, "residual %.3f mm RMS over %zu poses; cross: pivot, circle: contact point",
                res.rms_mm, fit.kept.size());
  cv::putText(img, line, {10, 46}, cv::FONT_HERSHEY_SIMPLEX, 0.55, cv::Scalar(255, 255, 255), 2);
  io::write_image(path, img);
}

nlohmann::json pivot_recording_meta(const PivotOptions& o, const kernels::RectifiedCamera& cam, int w, int h,
                                    double rate_hz) {
  nlohmann::json camera = io::camera_meta({w, h, rate_hz, cam});
  camera["rectified"] = true;
  camera["source"] = o.stereo.empty() ? "bench world, seed " + std::to_string(o.seed) : o.stereo;
  return {{"kind", "tissue-scan calibrate pivot"},
          {"build", version_line()},
          {"cpu_target", kernels::active_target()},
          {"seed", o.seed},
          {"stereo", o.stereo.empty() ? std::string("bench renderer") : o.stereo},
          {"camera", camera}};
}

std::atomic<bool> g_pivot_stop{false};
extern "C" void on_pivot_signal(int /*sig*/) { g_pivot_stop.store(true); }

/// SIGINT and SIGTERM end the live collection (its poses are still solved) while this lives.
struct PivotSignals {
  PivotSignals() {
    g_pivot_stop.store(false);
    std::signal(SIGINT, on_pivot_signal);
    std::signal(SIGTERM, on_pivot_signal);
  }
  ~PivotSignals() {
    std::signal(SIGINT, SIG_DFL);
    std::signal(SIGTERM, SIG_DFL);
  }
  PivotSignals(const PivotSignals&) = delete;
  PivotSignals& operator=(const PivotSignals&) = delete;
};
/// Poses an interrupted collection needs to be solved.
constexpr int kMinInterruptedPoses = 6;
/// A hand-rocked pose is taken when it has turned this far from every pose taken before.
constexpr double kPivotSeparationDeg = 2.0;

/// The live pivot's outcome (no truth: the probe is in a hand, not in the simulator).
struct LivePivot {
  PivotFit fit;
  int pairs = 0, seen = 0, taken = 0;
  double spread_deg = 0.0;
  bool interrupted = false;  ///< Ctrl-C ended the collection before --poses were taken
};

// The endoscope watches the probe's marker while a hand rocks the probe with its face's centre on a
// fixed point (a divot): each pair rectified, the marker tracked on the left image, a pose taken
// when it turned by 2 deg or more from every pose taken before (control::PivotPoseSelector), until
// --poses are taken, --seconds of pairs (their capture clock) have gone by or the source ends.
// Ctrl-C ends it too: the poses taken so far are solved when there are at least 6.
LivePivot run_live_pivot(const PivotOptions& o, std::unique_ptr<io::ScanRecorder>& recorder) {
  hal::sources::StereoSourceOptions so;
  so.rectified = o.rectified;
  std::unique_ptr<hal::sources::StereoSource> source = hal::sources::open_stereo_source(o.stereo, so);
  if (const Status st = source->configure(); !st.is_ok()) {
    throw io::InputError("calibrate pivot: --stereo: " + std::string(st.reason()));
  }
  const hal::CameraInfo ci = source->info();
  const EndoscopeGeometry geometry = endoscope_geometry("calibrate pivot", o.stereo, *source, o.calib, o.calib_units);
  if (!o.record.empty()) {  // the rectified pairs, with the camera that rectified them
    recorder = std::make_unique<io::ScanRecorder>(
        o.record, pivot_recording_meta(o, geometry.camera, ci.width_px, ci.height_px, ci.rate_hz));
  }
  if (const Status st = source->activate(); !st.is_ok()) {
    throw io::InputError("calibrate pivot: --stereo: " + std::string(st.reason()));
  }
  hal::StereoFrame frame;
  frame.left.reset(ci.width_px, ci.height_px, 3);
  frame.right.reset(ci.width_px, ci.height_px, 3);
  control::MarkerTracker tracker(geometry.camera);
  control::PivotPoseSelector selector(kPivotSeparationDeg);
  LivePivot r;
  r.fit.camera = geometry.camera;
  cv::Mat left, right, grey;
  const bool tty = isatty(STDERR_FILENO) != 0;
  std::int64_t first_ns = -1, last_report_ns = 0;
  // No pair for 5 s of wall time (whatever grab's failures were) stops the collection.
  constexpr auto kStall = std::chrono::seconds(5);
  auto last_pair = std::chrono::steady_clock::now();
  std::string ended;
  const PivotSignals signals;
  while (r.taken < o.poses) {
    if (g_pivot_stop.load()) {
      r.interrupted = true;
      ended = "--stereo " + o.stereo + ": interrupted";
      break;
    }
    constexpr std::int64_t kGrabNs = 200'000'000;
    const Status st = source->grab(frame, kGrabNs);
    if (st.code() == StatusCode::deactivate) {
      ended = st.reason();
      break;
    }
    if (!st.is_ok()) {
      if (std::chrono::steady_clock::now() - last_pair >= kStall) {
        throw io::InputError("calibrate pivot: --stereo " + o.stereo + ": no pair for 5 s (" +
                             std::string(st.reason()) + ")");
      }
      continue;
    }
    last_pair = std::chrono::steady_clock::now();
    if (first_ns < 0) first_ns = frame.capture_ns;
    if (static_cast<double>(frame.capture_ns - first_ns) * 1e-9 > o.seconds) {
      ended = "--stereo " + o.stereo + ": --seconds " + num(o.seconds) + " of pairs went by";
      break;
    }
    ++r.pairs;
    rectified_pair(geometry, frame, left, right);
    if (recorder && !recorder->stereo(frame.capture_ns, {frame.sequence, frame.capture_ns, true, left, right})) {
      throw io::InputError("calibrate pivot: --record " + recorder->path() + ": " + recorder->error());
    }
    cv::cvtColor(left, grey, cv::COLOR_BGR2GRAY);
    const auto e = tracker.update(
        ImageView<const std::uint8_t>(grey.data, grey.cols, grey.rows, static_cast<std::ptrdiff_t>(grey.step), 1),
        frame.capture_ns);
    if (e.found) {
      ++r.seen;
      (void)selector.offer(e.C_T_M);
      r.taken = static_cast<int>(selector.poses().size());
      left.copyTo(r.fit.last_left);
      r.fit.last_C_T_M = e.C_T_M;
    }
    if (tty) {
      std::fprintf(stderr, "\rcalibrate pivot: %d pairs, marker in %d, %d/%d poses taken, turned %.1f deg  ", r.pairs,
                   r.seen, r.taken, o.poses, selector.spread_deg());
    } else if (frame.capture_ns - last_report_ns >= 1'000'000'000) {
      last_report_ns = frame.capture_ns;
      std::fprintf(stderr, "calibrate pivot: %d pairs, marker in %d, %d/%d poses taken, turned %.1f deg\n", r.pairs,
                   r.seen, r.taken, o.poses, selector.spread_deg());
    }
  }
  if (tty) std::fputc('\n', stderr);
  r.spread_deg = selector.spread_deg();
  if (r.interrupted && r.taken >= kMinInterruptedPoses) {
    std::fprintf(stderr, "calibrate pivot: interrupted: solving the %d poses taken (of %d)\n", r.taken, o.poses);
  } else if (r.taken < o.poses) {
    throw io::InputError(
        "calibrate pivot: " + ended + " after " + std::to_string(r.pairs) + " pairs (the marker in " +
        std::to_string(r.seen) + ") with " + std::to_string(r.taken) + " of " + std::to_string(o.poses) +
        " poses taken (each turned " + num(kPivotSeparationDeg) + " deg or more from the others; turned " +
        num(r.spread_deg) + " deg in all): " +
        (r.interrupted
             ? "an interrupted collection is solved from " + std::to_string(kMinInterruptedPoses) + " poses on"
             : std::string("rock the probe further about its contact point, or lower --poses")));
  }
  try {
    r.fit.result = control::pivot_calibration_robust(selector.poses(), &r.fit.kept);
  } catch (const std::invalid_argument& e) {
    throw io::InputError(std::string("calibrate pivot: ") + e.what());
  }
  return r;
}

int run_pivot(const PivotOptions& o) {
  const bool live = !o.stereo.empty();
  if (o.hal != "mock") {
    throw io::InputError("calibrate pivot: --hal " + o.hal +
                         ": the pivot needs no arm: hold the probe with its face's centre on a fixed point, rock it "
                         "in view of the endoscope and give the endoscope, --stereo SOURCE (--hal mock without "
                         "--stereo: the bench world)");
  }
  if (live && o.mock_only_given) {
    throw io::InputError(
        "calibrate pivot: --seed and --tilt set the bench world's rocking; with --stereo the hand "
        "rocks the probe (leave them out)");
  }
  if (!live && (!o.calib.empty() || o.rectified)) {
    throw io::InputError("calibrate pivot: --calib and --rectified describe the endoscope: give --stereo SOURCE");
  }
  // The outputs' folders before anything is collected: a rocked probe's poses are not lost to a typo.
  for (const auto& [option, path] :
       {std::pair<const char*, const std::string&>{"-o", o.out}, {"--snapshot", o.snapshot}}) {
    const std::filesystem::path dir = std::filesystem::path(path).parent_path();
    std::error_code ec;
    if (!path.empty() && !dir.empty() && !std::filesystem::is_directory(dir, ec)) {
      throw io::InputError("calibrate pivot: " + std::string(option) + " " + path + ": the folder '" + dir.string() +
                           "' does not exist");
    }
  }
  // The probe described by --probe (read once: its geometry and its array length), or the bench's.
  io::ProbeFile described;
  if (!o.probe.empty()) described = io::read_probe_file(o.probe);
  const control::ProbeGeometry nominal =
      o.probe.empty() ? load_probe("") : control::ProbeGeometry{described.name, described.M_T_P};
  std::unique_ptr<io::ScanRecorder> rec;
  MockPivot mock;
  LivePivot lp;
  if (live) {
    std::fprintf(stderr,
                 "calibrate pivot: %s; rest the face's centre on a fixed point and rock the probe about it in view "
                 "of %s (%d poses, up to %s s)\n",
                 nominal.name.c_str(), o.stereo.c_str(), o.poses, num(o.seconds).c_str());
    lp = run_live_pivot(o, rec);
  } else {
    std::fprintf(stderr, "calibrate pivot: %s, %d poses rocked up to %.0f deg about the contact point (seed %llu)\n",
                 nominal.name.c_str(), o.poses, o.tilt_deg, static_cast<unsigned long long>(o.seed));
    if (!o.record.empty()) {
      const hal::mock::BenchConfig cfg;
      rec = std::make_unique<io::ScanRecorder>(
          o.record, pivot_recording_meta(o, cfg.rig.camera, cfg.rig.width_px, cfg.rig.height_px, cfg.camera_rate_hz));
    }
    mock = run_mock_pivot(o.seed, o.poses, o.tilt_deg, rec.get());
  }
  if (rec && !rec->close()) {
    throw io::InputError("calibrate pivot: --record " + o.record + ": " + rec->error());
  }
  const PivotFit& fit = live ? lp.fit : mock.fit;
  const control::PivotResult& res = fit.result;
  const std::vector<std::size_t>& kept = fit.kept;
  const control::ProbeGeometry calibrated = control::with_contact_point(nominal, res.p_M);
  if (!o.snapshot.empty()) write_pivot_snapshot(o.snapshot, fit);
  if (res.rms_mm > o.max_rms_mm) {
    throw io::InputError("calibrate pivot: the contact point moved while the probe was rocked (residual " +
                         num(res.rms_mm) + " mm RMS over " + std::to_string(kept.size()) +
                         " poses, above --max-rms-mm " + num(o.max_rms_mm) +
                         "): rest the face's centre in a divot and keep it there; no probe file written");
  }
  const Vec3 p = res.p_M;
  if (!o.out.empty()) {
    io::ProbeFile f;
    f.name = calibrated.name;
    f.M_T_P = calibrated.M_T_P;
    f.contact_source = "pivot";
    f.pivot_poses = static_cast<int>(kept.size());
    f.pivot_rms_mm = res.rms_mm;
    f.array_length_mm = described.array_length_mm;
    io::write_probe_file(o.out, f);
  }
  const int visited = live ? lp.pairs : mock.visited;
  const int unseen = live ? lp.pairs - lp.seen : mock.unseen;
  const nlohmann::json none;
  if (o.json) {
    io::emit_json_object({{"hal", live ? none : nlohmann::json(o.hal)},
                          {"stereo", live ? nlohmann::json(o.stereo) : none},
                          {"seed", live ? none : nlohmann::json(o.seed)},
                          {"poses", o.poses},
                          {"kept", kept.size()},
                          {"visited", visited},
                          {"unseen", unseen},
                          {"turned_deg", live ? nlohmann::json(lp.spread_deg) : none},
                          {"interrupted", live ? nlohmann::json(lp.interrupted) : none},
                          {"contact_point_mm", {m_to_mm(p.x()), m_to_mm(p.y()), m_to_mm(p.z())}},
                          {"pivot_point_mm", {m_to_mm(res.p_C.x()), m_to_mm(res.p_C.y()), m_to_mm(res.p_C.z())}},
                          {"contact_error_mm", live ? none : nlohmann::json(mock.contact_error_mm)},
                          {"pivot_error_mm", live ? none : nlohmann::json(mock.pivot_error_mm)},
                          {"rms_mm", res.rms_mm},
                          {"probe", calibrated.name},
                          {"recording", o.record.empty() ? none : nlohmann::json(o.record)},
                          {"snapshot", o.snapshot.empty() ? none : nlohmann::json(o.snapshot)},
                          {"output", o.out}});
  } else {
    if (live) {
      std::printf(
          "pivot calibration, --stereo %s: %d poses taken from %d pairs (%d without the marker), turned %.1f "
          "deg%s\n",
          o.stereo.c_str(), lp.taken, visited, unseen, lp.spread_deg, lp.interrupted ? " (interrupted)" : "");
    } else {
      std::printf("pivot calibration, --hal %s, %d poses (%d visited, %d without the marker), seed %llu\n",
                  o.hal.c_str(), o.poses, visited, unseen, static_cast<unsigned long long>(o.seed));
    }
    std::printf("  %-22s (%.3f, %.3f, %.3f) mm in the marker frame\n", "contact point", m_to_mm(p.x()), m_to_mm(p.y()),
                m_to_mm(p.z()));
    std::printf("  %-22s (%.3f, %.3f, %.3f) mm in the camera frame\n", "pivot point", m_to_mm(res.p_C.x()),
                m_to_mm(res.p_C.y()), m_to_mm(res.p_C.z()));
    if (live) {
      std::printf("  %-22s - (no truth: the probe is in a hand)\n", "contact point error");
    } else {
      std::printf("  %-22s %.3f mm (pivot %.3f mm) against the simulator's truth\n", "contact point error",
                  mock.contact_error_mm, mock.pivot_error_mm);
    }
    std::printf("  %-22s %.3f mm RMS over %zu poses (%zu left out as slipped)\n", "residual", res.rms_mm, kept.size(),
                static_cast<std::size_t>(live ? lp.taken : o.poses) - kept.size());
    if (!o.record.empty()) std::printf("  recorded: %s\n", o.record.c_str());
    if (!o.snapshot.empty()) std::printf("  snapshot: %s\n", o.snapshot.c_str());
    if (!o.out.empty()) std::printf("  written: %s\n", o.out.c_str());
  }
  return kExitOk;
}

// --stereo, --calib, --calib-units and --rectified: the endoscope of a calibration.
void add_endoscope_options(CLI::App& app, const std::string& what, std::string& stereo, std::string& calib,
                           std::string& units, bool& rectified) {
  app.add_option("--stereo", stereo,
                 what + " (v4l2:DEV[,DEV2]; video:, images:, record: too), rectified with --calib unless --rectified");
  app.add_option("--calib", calib, "The endoscope's stereo calibration (OpenCV FileStorage or ROS pair)");
  app.add_option("--calib-units", units, "The unit of T in --calib")
      ->check(CLI::IsMember({"mm", "m"}))
      ->capture_default_str();
  app.add_flag("--rectified", rectified, "The endoscope's pairs are rectified already");
}

}  // namespace

Subcommand calibrate_subcommand() {
  return {
      "calibrate",
      "Calibrations: hand-eye (the PSM base in the camera, the marker on the tool, the arm's joint offsets), "
      "pivot (the probe's contact point)",
      [](CLI::App& sub) -> Action {
        sub.require_subcommand(1);
        CLI::App* he = sub.add_subcommand("hand-eye", "Collect poses and solve the hand-eye calibration (Shah)");
        auto o = std::make_shared<CalibrateOptions>();
        add_arm_link_options(*he, o->link,
                             "against `tissue-scan board-emulator --lockstep --seed S` the bench camera watches "
                             "the emulator's arm; on real boards give the endoscope, --stereo");
        add_endoscope_options(*he, "With --hal qla on real boards: the endoscope", o->stereo, o->calib, o->calib_units,
                              o->rectified);
        he->add_option("--poses", o->poses, "Poses to collect")->check(CLI::Range(3, 200))->capture_default_str();
        he->add_option("--seed", o->seed, "Seed of the pose spread and of the mock's model errors")
            ->capture_default_str();
        he->add_option("--trials", o->trials, "Repeat with seeds S, S+1, ... and report the median error (mock)")
            ->check(CLI::Range(1, 100))
            ->capture_default_str();
        he->add_option("--model-errors", o->model_errors,
                       "The mock arm's unmodelled joint offsets (+-0.5 deg, insertion +-1 mm) and link length "
                       "errors: true or false")
            ->capture_default_str();
        he->add_option("--tool", o->tool,
                       "The PSM's tool, a dVRK tool JSON file (default: the built-in Cadiere forceps 400049)");
        he->add_option("--kinematics", o->kinematics, "The arm's dVRK kinematics file (default: the Classic PSM's)")
            ->check(CLI::ExistingFile);
        he->add_option("--method", o->method,
                       "shah: Shah's hand-eye solution alone; kinematic: then C_T_B, E_T_M and the arm's joint "
                       "offsets refined together")
            ->check(CLI::IsMember({"shah", "kinematic"}))
            ->capture_default_str();
        he->add_option("-o,--output", o->out, "Write the result to this YAML file (read by the scan)");
        he->add_flag("--json", o->json, "Print one JSON object on stdout");
        CLI::App* pv = sub.add_subcommand(
            "pivot", "Rock the probe about its contact point and find that point in the marker frame");
        auto po = std::make_shared<PivotOptions>();
        pv->add_option("--hal", po->hal, "mock: the bench world rocks the probe (without --stereo)")
            ->capture_default_str();
        add_endoscope_options(*pv, "The endoscope watching a hand rock the probe about a fixed point", po->stereo,
                              po->calib, po->calib_units, po->rectified);
        pv->add_option("--seconds", po->seconds, "With --stereo: give up after this much of the camera's time")
            ->check(CLI::Range(1.0, 3600.0))
            ->capture_default_str();
        pv->add_option("--max-rms-mm", po->max_rms_mm,
                       "Refuse the result (write nothing) when the fit's residual is above this")
            ->check(CLI::Range(0.0, 100.0))
            ->capture_default_str();
        pv->add_option("--snapshot", po->snapshot,
                       "Draw the result on the last image the marker was seen in (its axes, the pivot, the contact "
                       "point) and write it here (PNG)");
        pv->add_option("--record", po->record,
                       "Record the pairs watched (rectified) to this file; replay with --stereo record:FILE");
        pv->add_option("--poses", po->poses, "Marker poses to collect")
            ->check(CLI::Range(4, 200))
            ->capture_default_str();
        auto* seed_opt = pv->add_option("--seed", po->seed, "Seed of the tilts (the mock)")->capture_default_str();
        auto* tilt_opt = pv->add_option("--tilt", po->tilt_deg, "Largest tilt about the contact point (deg; the mock)")
                             ->check(CLI::Range(5.0, 45.0))
                             ->capture_default_str();
        pv->callback([po, seed_opt, tilt_opt]() { po->mock_only_given = seed_opt->count() + tilt_opt->count() > 0; });
        pv->add_option("--probe", po->probe,
                       "The probe description file whose contact point is refined (default: the bench world's "
                       "KeyDot plate probe)");
        pv->add_option("-o,--output", po->out, "Write the probe file with the calibrated contact point");
        pv->add_flag("--json", po->json, "Print one JSON object on stdout");
        return [o, po, pv]() -> int { return pv->parsed() ? run_pivot(*po) : run_calibrate(*o); };
      }};
}

}  // namespace ts::app
