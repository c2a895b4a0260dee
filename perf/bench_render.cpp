// The bench world's stereo renderer (both views, z-buffer, shading, blur, noise, ground truth)
// against the cheapest synthetic stereo pair OpenCV makes: the texture warped onto a flat plane in
// each view with cv::warpPerspective (no depth, no occlusion, no lighting). Single-threaded, at
// the endoscope's 720x576. The target is a pair in under 12 ms on one core.
#include <benchmark/benchmark.h>

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <string>

#include "support/peer_report.hpp"
#include "ts/hal/mock/bench_world.hpp"

namespace {

ts::hal::mock::BenchConfig bench_config() {
  ts::hal::mock::BenchConfig c;
  c.motion = {ts::hal::MotionKind::free_form, ts::hal::Axis::x, 1};
  c.texture = std::string(TS_TEST_DATA_DIR) + "/tracking/surgt_labelling_invivo/left_0000.png";
  return c;
}

void ours_render_pair(benchmark::State& state) {
  cv::setNumThreads(1);
  ts::hal::mock::BenchWorld world(bench_config());
  ts::hal::mock::RenderedPair pair;
  std::uint64_t k = 0;
  double raster = 0, shade = 0, post = 0;
  for (auto _ : state) {
    world.render(0.04 * static_cast<double>(k), k, pair);
    raster += world.renderer().times().raster_ms;
    shade += world.renderer().times().shade_ms;
    post += world.renderer().times().post_ms;
    ++k;
    benchmark::DoNotOptimize(pair.left.data);
  }
  const auto n = static_cast<double>(k);
  state.counters["raster_ms"] = raster / n;
  state.counters["shade_ms"] = shade / n;
  state.counters["post_ms"] = post / n;
}

void opencv_warp_pair(benchmark::State& state) {
  cv::setNumThreads(1);
  const auto cfg = bench_config();
  const cv::Mat tex = ts::hal::mock::load_texture(cfg.texture);
  ts::hal::mock::BenchWorld world(cfg);
  const auto& cam = cfg.rig.camera;
  cv::Mat left, right;
  std::uint64_t k = 0;
  for (auto _ : state) {
    // Homography of the rim plane (z = 0 in T) into each view.
    const ts::Pose C_T_T = world.tissue_pose(0.04 * static_cast<double>(k));
    for (int v = 0; v < 2; ++v) {
      const double bx = v == 0 ? 0.0 : static_cast<double>(cam.baseline_m);
      const auto& sh = cfg.phantom;
      cv::Point2f src[4] = {{0, 0},
                            {static_cast<float>(tex.cols - 1), 0},
                            {static_cast<float>(tex.cols - 1), static_cast<float>(tex.rows - 1)},
                            {0, static_cast<float>(tex.rows - 1)}};
      cv::Point2f dst[4];
      const double xs[4] = {-0.5, 0.5, 0.5, -0.5}, ys[4] = {-0.5, -0.5, 0.5, 0.5};
      for (int i = 0; i < 4; ++i) {
        const ts::Vec3 p = C_T_T * ts::Vec3(xs[i] * sh.width_m, ys[i] * sh.depth_m, 0.0) - ts::Vec3(bx, 0, 0);
        dst[i] = {static_cast<float>(static_cast<double>(cam.f_px) * p.x() / p.z() + static_cast<double>(cam.cx)),
                  static_cast<float>(static_cast<double>(cam.f_px) * p.y() / p.z() + static_cast<double>(cam.cy))};
      }
      cv::warpPerspective(tex, v == 0 ? left : right, cv::getPerspectiveTransform(src, dst), cv::Size(720, 576));
    }
    ++k;
    benchmark::DoNotOptimize(left.data);
    benchmark::DoNotOptimize(right.data);
  }
}

}  // namespace

BENCHMARK(ours_render_pair)->Unit(benchmark::kMillisecond)->Repetitions(3)->ReportAggregatesOnly(true);
BENCHMARK(opencv_warp_pair)->Unit(benchmark::kMillisecond)->Repetitions(3)->ReportAggregatesOnly(true);

int main(int argc, char** argv) {
  return ts::perf::run_peer_benchmarks(
      argc, argv, "bench_render",
      {{"stereo pair 720x576 (ours: z-buffer, shading, ground truth)", "ours_render_pair", "opencv_warp_pair",
        "cv::warpPerspective of a flat plane"}});
}
