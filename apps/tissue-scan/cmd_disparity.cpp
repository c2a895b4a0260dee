// `tissue-scan disparity LEFT RIGHT -o OUT.pfm`: ELAS disparity of a rectified pair.
#include <algorithm>
#include <cstdio>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "cli.hpp"
#include "stereo_options.hpp"
#include "ts/io/errors.hpp"
#include "ts/io/image_files.hpp"
#include "ts/io/json_output.hpp"
#include "ts/kernels/dispatch.hpp"
#include "ts/kernels/stereo/elas.hpp"

namespace ts::app {
namespace {

struct Options {
  std::string left, right, out;
  ElasOptions elas{"middlebury", 255};
  int repeat = 1;
  bool json = false;
  bool dense = false;
  bool no_subpixel = false;
};

int run(const Options& o) {
  const cv::Mat l = io::load_gray(o.left);
  const cv::Mat r = io::load_gray(o.right);
  if (l.size() != r.size()) {
    throw io::InputError("LEFT '" + o.left + "' is " + std::to_string(l.cols) + "x" + std::to_string(l.rows) +
                         " but RIGHT '" + o.right + "' is " + std::to_string(r.cols) + "x" + std::to_string(r.rows) +
                         ": a rectified pair has one size");
  }
  auto p = elas_params_of(o.elas);
  p.dense = o.dense;
  p.subpixel = !o.no_subpixel;
  if (l.cols < 16 || l.rows < 16) {
    throw io::InputError("the images are " + std::to_string(l.cols) + "x" + std::to_string(l.rows) +
                         ": ELAS needs at least 16x16 pixels");
  }
  kernels::stereo::Elas elas(p, l.cols, l.rows);
  Image<float> disparity(l.cols, l.rows);
  std::vector<double> ms;
  Status status;
  for (int i = 0; i < o.repeat; ++i) {
    status = elas.compute(io::view_of(l), io::view_of(r), disparity);
    ms.push_back(elas.stats().total_ms);
    if (o.repeat > 1) {
      std::fprintf(stderr, "\rdisparity: run %d/%d, %.1f ms", i + 1, o.repeat, ms.back());
    }
  }
  if (o.repeat > 1) {
    std::fputc('\n', stderr);
  }
  if (!status.is_ok()) {
    throw io::InputError(std::string(status.reason()) + " (LEFT '" + o.left + "', RIGHT '" + o.right + "')");
  }
  io::write_pfm(o.out, disparity);
  std::nth_element(ms.begin(), ms.begin() + static_cast<std::ptrdiff_t>(ms.size() / 2), ms.end());
  const double median_ms = ms[ms.size() / 2];
  const auto& s = elas.stats();
  if (o.json) {
    io::emit_json_object({{"width", l.cols},
                          {"height", l.rows},
                          {"preset", o.elas.preset},
                          {"max_disparity", o.elas.max_disparity},
                          {"dense", o.dense},
                          {"subpixel", !o.no_subpixel},
                          {"repeat", o.repeat},
                          {"median_ms", median_ms},
                          {"density", s.density},
                          {"support_points", s.support_points},
                          {"triangles", {{"left", s.triangles_left}, {"right", s.triangles_right}}},
                          {"stages_ms",
                           {{"descriptor", s.descriptor_ms},
                            {"support", s.support_ms},
                            {"triangulation", s.triangulation_ms},
                            {"grid", s.grid_ms},
                            {"matching", s.matching_ms},
                            {"postprocess", s.postprocess_ms},
                            {"filter", s.filter_ms}}},
                          {"simd_target", kernels::active_target()},
                          {"output", o.out}});
  } else {
    std::printf("%s: %dx%d, preset %s, %d support points, density %.1f %%, median %.1f ms over %d run(s) (%s)\n",
                o.out.c_str(), l.cols, l.rows, o.elas.preset.c_str(), s.support_points, 100.0 * s.density, median_ms,
                o.repeat, kernels::active_target().c_str());
  }
  return kExitOk;
}

}  // namespace

Subcommand disparity_subcommand() {
  return {"disparity", "ELAS disparity of a rectified stereo pair, written as a Middlebury PFM",
          [](CLI::App& sub) -> Action {
            auto o = std::make_shared<Options>();
            sub.add_option("LEFT", o->left, "Rectified left image (colour or grey)")->required();
            sub.add_option("RIGHT", o->right, "Rectified right image")->required();
            sub.add_option("-o,--output", o->out, "Output disparity map (.pfm, +inf = no estimate)")->required();
            add_elas_options(sub, o->elas);
            sub.add_option("--repeat", o->repeat, "Run the computation N times and report the median time")
                ->check(CLI::Range(1, 100000))
                ->capture_default_str();
            sub.add_flag("--dense", o->dense, "Search every disparity at every pixel (slower)");
            sub.add_flag("--no-subpixel", o->no_subpixel, "Integer disparities, as libelas");
            sub.add_flag("--json", o->json, "Print one JSON object on stdout");
            return [o] { return run(*o); };
          }};
}

}  // namespace ts::app
