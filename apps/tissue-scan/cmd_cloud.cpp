// `tissue-scan cloud LEFT RIGHT --calib CALIB.yaml -o OUT.ply`: raw (or rectified) pair ->
// rectification -> ELAS -> organised point cloud + normals -> PLY of the valid points. The pair may
// come from a stereo source instead (`--stereo v4l2:... | video:... | images:... | record:...`,
// hal/sources), its frame `--frame N`; a recording carries its rectified camera (no --calib).
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <memory>
#include <nlohmann/json.hpp>
#include <opencv2/imgproc.hpp>
#include <optional>
#include <string>
#include <vector>

#include "cli.hpp"
#include "stereo_options.hpp"
#include "ts/hal/sources/stereo_sources.hpp"
#include "ts/io/calibration.hpp"
#include "ts/io/errors.hpp"
#include "ts/io/image_files.hpp"
#include "ts/io/json_output.hpp"
#include "ts/kernels/geometry/cloud.hpp"
#include "ts/kernels/stereo/elas.hpp"

namespace ts::app {
namespace {

struct Options {
  std::string left, right, calib, out, stereo;
  int frame = 0;
  bool rectified = false;
  std::string units = "mm";
  ElasOptions elas{"middlebury", 128};
  int normal_step = 2;
  bool json = false;
};

/// Frame `o.frame` of the stereo source `o.stereo`, and the source's rectified camera if it has one.
struct SourcePair {
  cv::Mat left, right;
  bool rectified = false;
  std::optional<kernels::RectifiedCamera> camera;
};
SourcePair grab_from_source(const Options& o) {
  hal::sources::StereoSourceOptions so;
  so.rectified = o.rectified;
  auto src = hal::sources::open_stereo_source(o.stereo, so);
  if (const Status s = src->configure(); !s.is_ok())
    throw io::InputError("cloud: --stereo: " + std::string(s.reason()));
  if (const Status s = src->activate(); !s.is_ok()) throw io::InputError("cloud: --stereo: " + std::string(s.reason()));
  const hal::CameraInfo info = src->info();
  hal::StereoFrame f;
  f.left.reset(info.width_px, info.height_px, 3);
  f.right.reset(info.width_px, info.height_px, 3);
  for (int k = 0; k <= o.frame; ++k) {
    const Status s = src->grab(f, 2'000'000'000);
    if (!s.is_ok()) {
      src->finalize();
      throw io::InputError("cloud: --stereo: frame " + std::to_string(k) +
                           (k < o.frame ? " (on the way to --frame " + std::to_string(o.frame) + ")" : "") + ": " +
                           std::string(s.reason()));
    }
  }
  src->finalize();
  std::fprintf(stderr, "cloud: %s: pair %llu (%dx%d%s)\n", o.stereo.c_str(),
               static_cast<unsigned long long>(f.sequence), info.width_px, info.height_px,
               f.rectified ? ", rectified" : "");
  return {io::mat_of(f.left).clone(), io::mat_of(f.right).clone(), f.rectified, src->rectified_camera()};
}

int run(const Options& o) {
  const bool from_source = !o.stereo.empty();
  if (from_source == !o.left.empty()) {
    throw io::InputError(from_source ? "cloud: give LEFT RIGHT or --stereo, not both"
                                     : "cloud: give LEFT RIGHT images or a --stereo source");
  }
  if (!from_source && o.right.empty()) throw io::InputError("cloud: RIGHT is missing");
  SourcePair sp;
  if (from_source) {
    sp = grab_from_source(o);
  } else {
    sp.left = io::load_bgr(o.left);
    sp.right = io::load_bgr(o.right);
    sp.rectified = o.rectified;
    if (sp.left.size() != sp.right.size()) {
      throw io::InputError("LEFT '" + o.left + "' and RIGHT '" + o.right + "' differ in size");
    }
  }
  const cv::Mat& raw_l = sp.left;
  const cv::Mat& raw_r = sp.right;
  io::Rectification rect;
  if (!o.calib.empty()) {
    const auto calib = io::read_stereo_calibration(o.calib, o.units == "m" ? io::LengthUnit::m : io::LengthUnit::mm);
    rect = io::compute_rectification(calib, raw_l.size());
  } else if (sp.camera) {
    rect.size = raw_l.size();
    rect.camera = *sp.camera;  // the recording's rectified camera (its pairs are rectified)
  } else {
    throw io::InputError("cloud: --calib is required (only a recording carries its rectified camera)");
  }
  cv::Mat l = raw_l, r = raw_r;
  if (!sp.rectified) {
    io::rectify(rect, raw_l, raw_r, l, r);
  }
  cv::Mat gl, gr;
  cv::cvtColor(l, gl, cv::COLOR_BGR2GRAY);
  cv::cvtColor(r, gr, cv::COLOR_BGR2GRAY);
  const auto p = elas_params_of(o.elas);
  kernels::stereo::Elas elas(p, l.cols, l.rows);
  Image<float> disparity(l.cols, l.rows), xyz(l.cols, l.rows, 3), nrm(l.cols, l.rows, 3);
  const Status s = elas.compute(io::view_of(gl), io::view_of(gr), disparity);
  if (!s.is_ok()) {
    throw io::InputError(std::string(s.reason()) + (from_source ? " (--stereo " + o.stereo + ")"
                                                                : " (LEFT '" + o.left + "', RIGHT '" + o.right + "')"));
  }
  kernels::reproject(disparity.cview(), rect.camera, xyz);
  kernels::normals(xyz.cview(), o.normal_step, nrm);
  std::vector<io::CloudPoint> pts;
  pts.reserve(static_cast<std::size_t>(l.cols) * static_cast<std::size_t>(l.rows));
  std::vector<float> depths;
  for (int v = 0; v < l.rows; ++v) {
    for (int u = 0; u < l.cols; ++u) {
      const float* P = &xyz.at(u, v, 0);
      const float* n = &nrm.at(u, v, 0);
      if (std::isnan(P[0]) || std::isnan(n[0])) {
        continue;
      }
      const auto& c = l.at<cv::Vec3b>(v, u);
      pts.push_back({P[0], P[1], P[2], n[0], n[1], n[2], c[2], c[1], c[0]});
      depths.push_back(P[2]);
    }
  }
  io::write_ply(o.out, pts.data(), pts.size());
  double median_mm = 0.0;
  if (!depths.empty()) {
    std::nth_element(depths.begin(), depths.begin() + static_cast<std::ptrdiff_t>(depths.size() / 2), depths.end());
    median_mm = 1e3 * static_cast<double>(depths[depths.size() / 2]);
  }
  const double valid = static_cast<double>(pts.size()) / (static_cast<double>(l.cols) * l.rows);
  if (o.json) {
    io::emit_json_object({{"points", pts.size()},
                          {"valid_fraction", valid},
                          {"median_depth_mm", median_mm},
                          {"focal_px", rect.camera.f_px},
                          {"baseline_mm", 1e3 * static_cast<double>(rect.camera.baseline_m)},
                          {"disparity_ms", elas.stats().total_ms},
                          {"output", o.out}});
  } else {
    std::printf("%s: %zu points (%.1f %% of the pixels), median depth %.1f mm (f %.1f px, baseline %.2f mm)\n",
                o.out.c_str(), pts.size(), 100.0 * valid, median_mm, static_cast<double>(rect.camera.f_px),
                1e3 * static_cast<double>(rect.camera.baseline_m));
  }
  return kExitOk;
}

}  // namespace

Subcommand cloud_subcommand() {
  return {"cloud", "Point cloud with normals (PLY) from a stereo pair and its calibration",
          [](CLI::App& sub) -> Action {
            auto o = std::make_shared<Options>();
            sub.add_option("LEFT", o->left, "Left image (raw unless --rectified)");
            sub.add_option("RIGHT", o->right, "Right image");
            sub.add_option("--stereo", o->stereo,
                           "A stereo source instead of LEFT RIGHT: v4l2:DEV[,DEV2], video:FILE[,FILE2], "
                           "images:LEFT_PATTERN,RIGHT_PATTERN (printf, e.g. left_%04d.png) or record:FILE");
            sub.add_option("--frame", o->frame, "With --stereo: the pair to use (0 = the first)")
                ->check(CLI::Range(0, 1000000))
                ->capture_default_str();
            sub.add_option("--calib", o->calib,
                           "OpenCV FileStorage stereo calibration (M1 D1 M2 D2 R T), or a ROS camera_info pair "
                           "LEFT.yaml,RIGHT.yaml; required except for a record: source");
            sub.add_option("-o,--output", o->out, "Output PLY (binary little endian)")->required();
            sub.add_flag("--rectified", o->rectified, "The images are already rectified");
            sub.add_option("--calib-units", o->units, "Unit of T in the calibration file")
                ->check(CLI::IsMember({"mm", "m"}))
                ->capture_default_str();
            add_elas_options(sub, o->elas);
            sub.add_option("--normal-step", o->normal_step, "Pixels between the points of the normals' derivatives")
                ->check(CLI::Range(1, 50))
                ->capture_default_str();
            sub.add_flag("--json", o->json, "Print one JSON object on stdout");
            return [o] { return run(*o); };
          }};
}

}  // namespace ts::app
