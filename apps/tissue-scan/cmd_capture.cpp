// `tissue-scan capture [--stereo SPEC] [--ultrasound SPEC] [--frames N] -o DIR [--json]`: grabs
// pairs and/or ultrasound frames from the sources (hal/sources) and writes them as image
// sequences (left_0000.png, right_0000.png, us_0000.png) with their capture times (frames.csv), for
// bringing a camera or a frame grabber up and for making `images:` sequences. Reports the rate
// measured from the capture times and the drops.
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "cli.hpp"
#include "ts/hal/sources/stereo_sources.hpp"
#include "ts/hal/sources/ultrasound_sources.hpp"
#include "ts/io/errors.hpp"
#include "ts/io/image_files.hpp"
#include "ts/io/json_output.hpp"

namespace ts::app {
namespace {

struct CaptureOptions {
  std::string stereo, ultrasound, crop, out;
  int frames = 25;
  double timeout_ms = 2000.0;
  double lateral_mm = 0.2, axial_mm = 0.1;
  bool rectified = false;
  bool json = false;
};

struct CaptureStream {
  std::string name;
  long long frames = 0;
  std::int64_t first_ns = 0, last_ns = 0;
  std::uint64_t first_seq = 0, last_seq = 0;
  std::uint64_t dropped = 0;
  std::string end;

  void add(std::int64_t t, std::uint64_t seq) {
    if (frames == 0) first_ns = t, first_seq = seq;
    last_ns = t;
    last_seq = seq;
    ++frames;
  }
  [[nodiscard]] double rate_hz() const {
    return frames > 1 && last_ns > first_ns
               ? 1e9 * static_cast<double>(frames - 1) / static_cast<double>(last_ns - first_ns)
               : 0.0;
  }
  /// Sequence numbers skipped by the source itself (a live device's own drops, a file's gaps).
  [[nodiscard]] std::uint64_t gaps() const {
    return frames > 0 ? last_seq - first_seq + 1 - static_cast<std::uint64_t>(frames) : 0;
  }
  [[nodiscard]] nlohmann::json json() const {
    return {{"frames", frames},     {"rate_hz", rate_hz()}, {"dropped", dropped}, {"sequence_gaps", gaps()},
            {"first_ns", first_ns}, {"last_ns", last_ns},   {"end", end}};
  }
};

int run_capture(const CaptureOptions& o) {
  if (o.stereo.empty() && o.ultrasound.empty()) {
    throw io::InputError("capture: give --stereo SPEC, --ultrasound SPEC or both");
  }
  ensure_output_dir(o.out);
  const std::filesystem::path dir(o.out);
  const auto timeout_ns = static_cast<std::int64_t>(o.timeout_ms * 1e6);
  std::unique_ptr<hal::sources::StereoSource> cam;
  std::unique_ptr<hal::UltrasoundSource> us;
  hal::StereoFrame pair;
  hal::UltrasoundFrame frame;
  if (!o.stereo.empty()) {
    hal::sources::StereoSourceOptions so;
    so.rectified = o.rectified;
    cam = hal::sources::open_stereo_source(o.stereo, so);
    if (const Status s = cam->configure(); !s.is_ok())
      throw io::InputError("capture: --stereo: " + std::string(s.reason()));
    const hal::CameraInfo ci = cam->info();
    pair.left.reset(ci.width_px, ci.height_px, 3);
    pair.right.reset(ci.width_px, ci.height_px, 3);
    std::fprintf(stderr, "capture: %s: %dx%d at %.1f Hz\n", o.stereo.c_str(), ci.width_px, ci.height_px, ci.rate_hz);
  }
  if (!o.ultrasound.empty()) {
    hal::sources::UltrasoundSourceOptions uo;
    if (!o.crop.empty()) uo.crop = hal::sources::parse_crop(o.crop);
    uo.lateral_spacing_m = o.lateral_mm * 1e-3;
    uo.axial_spacing_m = o.axial_mm * 1e-3;
    us = hal::sources::open_ultrasound_source(o.ultrasound, uo);
    if (const Status s = us->configure(); !s.is_ok()) {
      if (cam) cam->finalize();
      throw io::InputError("capture: --ultrasound: " + std::string(s.reason()));
    }
    const hal::UltrasoundInfo ui = us->info();
    frame.image.reset(ui.width_px, ui.height_px, 1);
    std::fprintf(stderr, "capture: %s: %dx%d B-mode at %.1f Hz\n", o.ultrasound.c_str(), ui.width_px, ui.height_px,
                 ui.rate_hz);
  }
  if (cam && !cam->activate().is_ok()) throw io::InputError("capture: --stereo " + o.stereo + " does not start");
  if (us && !us->activate().is_ok()) throw io::InputError("capture: --ultrasound " + o.ultrasound + " does not start");
  std::ofstream csv(dir / "frames.csv");
  csv << "stream,index,sequence,capture_ns\n";
  CaptureStream st, ut;
  st.name = "stereo";
  ut.name = "ultrasound";
  std::string error;
  const bool tty = isatty(STDERR_FILENO) != 0;
  for (int k = 0; k < o.frames && error.empty() && (cam || us); ++k) {
    char name[40];
    if (cam) {
      const Status s = cam->grab(pair, timeout_ns);
      if (s.code() == StatusCode::deactivate) {
        st.end = std::string(s.reason());
        cam->finalize();
        cam.reset();
      } else if (!s.is_ok()) {
        error = "stereo: " + std::string(s.reason());
        break;
      } else {
        std::snprintf(name, sizeof name, "left_%04d.png", static_cast<int>(st.frames));
        io::write_image((dir / name).string(), io::mat_of(pair.left));
        std::snprintf(name, sizeof name, "right_%04d.png", static_cast<int>(st.frames));
        io::write_image((dir / name).string(), io::mat_of(pair.right));
        csv << "stereo," << st.frames << ',' << pair.sequence << ',' << pair.capture_ns << '\n';
        st.add(pair.capture_ns, pair.sequence);
        st.dropped = cam->dropped();
      }
    }
    if (us) {
      const Status s = us->grab(frame, timeout_ns);
      if (s.code() == StatusCode::deactivate) {
        ut.end = std::string(s.reason());
        us->finalize();
        us.reset();
      } else if (!s.is_ok()) {
        error = "ultrasound: " + std::string(s.reason());
        break;
      } else {
        std::snprintf(name, sizeof name, "us_%04d.png", static_cast<int>(ut.frames));
        io::write_image((dir / name).string(), io::mat_of(frame.image));
        csv << "ultrasound," << ut.frames << ',' << frame.sequence << ',' << frame.capture_ns << '\n';
        ut.add(frame.capture_ns, frame.sequence);
      }
    }
    if (tty) std::fprintf(stderr, "\rcapture: %d/%d", k + 1, o.frames);
  }
  if (tty) std::fputc('\n', stderr);
  if (cam) cam->finalize();
  if (us) us->finalize();
  csv.flush();
  if (!csv) throw io::InputError("capture: cannot write '" + (dir / "frames.csv").string() + "'");
  nlohmann::json j = {{"output", o.out}};
  if (!o.stereo.empty()) j["stereo"] = st.json();
  if (!o.ultrasound.empty()) j["ultrasound"] = ut.json();
  j["error"] = error.empty() ? nlohmann::json(nullptr) : nlohmann::json(error);
  if (o.json) {
    io::emit_json_object(j);
  } else {
    for (const CaptureStream* s : {&st, &ut}) {
      if ((s == &st && o.stereo.empty()) || (s == &ut && o.ultrasound.empty())) continue;
      std::printf("%-10s %lld frames, %.2f Hz from the capture times, %llu dropped, %llu sequence gaps%s%s\n",
                  s->name.c_str(), s->frames, s->rate_hz(), static_cast<unsigned long long>(s->dropped),
                  static_cast<unsigned long long>(s->gaps()), s->end.empty() ? "" : "; ", s->end.c_str());
    }
    std::printf("written to %s (frames.csv: stream, index, sequence, capture_ns)\n", o.out.c_str());
  }
  if (!error.empty()) {
    std::fprintf(stderr, "capture: %s\n", error.c_str());
    return kExitFailure;
  }
  return kExitOk;
}

}  // namespace

Subcommand capture_subcommand() {
  return {"capture", "Grab stereo pairs and/or ultrasound frames from their sources into image sequences",
          [](CLI::App& sub) -> Action {
            auto o = std::make_shared<CaptureOptions>();
            sub.add_option("--stereo", o->stereo,
                           "v4l2:DEV[,DEV2], video:FILE[,FILE2], images:LEFT_PATTERN,RIGHT_PATTERN or record:FILE");
            sub.add_option("--ultrasound", o->ultrasound, "v4l2:DEV (frame grabber), video:FILE or record:FILE");
            sub.add_option("--crop", o->crop,
                           "The B-mode region of the ultrasound frames, X,Y,WxH pixels (default: all)");
            sub.add_option("--lateral-mm", o->lateral_mm, "Ultrasound pixel spacing across the probe (mm per column)")
                ->check(CLI::PositiveNumber)
                ->capture_default_str();
            sub.add_option("--axial-mm", o->axial_mm, "Ultrasound pixel spacing in depth (mm per row)")
                ->check(CLI::PositiveNumber)
                ->capture_default_str();
            sub.add_flag("--rectified", o->rectified, "The stereo pairs are rectified already");
            sub.add_option("--frames", o->frames, "How many to grab from each source (fewer if a file ends)")
                ->check(CLI::Range(1, 1000000))
                ->capture_default_str();
            sub.add_option("--timeout-ms", o->timeout_ms, "Longest wait for one frame of a live device")
                ->check(CLI::Range(1.0, 60000.0))
                ->capture_default_str();
            sub.add_option("-o,--output", o->out, "Directory for the images and frames.csv")->required();
            sub.add_flag("--json", o->json, "Print one JSON object on stdout");
            return [o] { return run_capture(*o); };
          }};
}

}  // namespace ts::app
