// ELAS (robotics, middlebury) against OpenCV's StereoSGBM (3-way) and StereoBM on the same 720x576
// pair, single-threaded, in one process: per-stage times of ELAS and the ratios.
// The pair is the Middlebury cones pair of tests/data resized to 720x576 (as in elas_anchor.md),
// searched over 0..95 (the resized pair's range).
#include <benchmark/benchmark.h>

#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <string>

#include "support/peer_report.hpp"
#include "ts/kernels/stereo/elas.hpp"

namespace {

constexpr int kMaxDisp = 95;

const cv::Mat& pair_image(int which) {
  static const std::array<cv::Mat, 2> pair = [] {
    std::array<cv::Mat, 2> p;
    const std::string dir = std::string(TS_TEST_DATA_DIR) + "/stereo/cones/";
    for (int i = 0; i < 2; ++i) {
      cv::Mat g = cv::imread(dir + (i == 0 ? "imL.png" : "imR.png"), cv::IMREAD_GRAYSCALE);
      cv::resize(g, p[static_cast<std::size_t>(i)], cv::Size(720, 576), 0, 0, cv::INTER_LINEAR);
    }
    return p;
  }();
  return pair[static_cast<std::size_t>(which)];
}

void run_elas(benchmark::State& state, ts::kernels::stereo::ElasPreset preset) {
  const cv::Mat& l = pair_image(0);
  const cv::Mat& r = pair_image(1);
  auto p = ts::kernels::stereo::elas_params(preset);
  p.disp_max = kMaxDisp;
  ts::kernels::stereo::Elas elas(p, l.cols, l.rows);
  ts::Image<float> d(l.cols, l.rows);
  const ts::ImageView<const std::uint8_t> lv(l.data, l.cols, l.rows, static_cast<std::ptrdiff_t>(l.step));
  const ts::ImageView<const std::uint8_t> rv(r.data, r.cols, r.rows, static_cast<std::ptrdiff_t>(r.step));
  for (auto _ : state) {
    const auto s = elas.compute(lv, rv, d);
    benchmark::DoNotOptimize(s);
    benchmark::ClobberMemory();
  }
  const auto& st = elas.stats();
  state.counters["descriptor_ms"] = st.descriptor_ms;
  state.counters["support_ms"] = st.support_ms;
  state.counters["triangulation_ms"] = st.triangulation_ms;
  state.counters["grid_ms"] = st.grid_ms;
  state.counters["matching_ms"] = st.matching_ms;
  state.counters["postprocess_ms"] = st.postprocess_ms;
  state.counters["filter_ms"] = st.filter_ms;
  state.counters["density"] = st.density;
}
void elas_robotics(benchmark::State& s) { run_elas(s, ts::kernels::stereo::ElasPreset::robotics); }
void elas_middlebury(benchmark::State& s) { run_elas(s, ts::kernels::stereo::ElasPreset::middlebury); }

void opencv_sgbm_3way(benchmark::State& state) {
  cv::setNumThreads(1);
  auto sgbm = cv::StereoSGBM::create(0, 96, 5, 8 * 25, 32 * 25, 1, 63, 10, 100, 2, cv::StereoSGBM::MODE_SGBM_3WAY);
  cv::Mat d;
  for (auto _ : state) {
    sgbm->compute(pair_image(0), pair_image(1), d);
    benchmark::DoNotOptimize(d.data);
  }
}
void opencv_bm(benchmark::State& state) {
  cv::setNumThreads(1);
  auto bm = cv::StereoBM::create(96, 9);
  bm->setPreFilterCap(31);
  bm->setTextureThreshold(10);
  bm->setUniquenessRatio(15);
  bm->setSpeckleWindowSize(100);
  bm->setSpeckleRange(32);
  bm->setDisp12MaxDiff(1);
  cv::Mat d;
  for (auto _ : state) {
    bm->compute(pair_image(0), pair_image(1), d);
    benchmark::DoNotOptimize(d.data);
  }
}

}  // namespace

BENCHMARK(elas_robotics)->Unit(benchmark::kMillisecond)->Repetitions(9)->ReportAggregatesOnly(true);
BENCHMARK(elas_middlebury)->Unit(benchmark::kMillisecond)->Repetitions(9)->ReportAggregatesOnly(true);
BENCHMARK(opencv_sgbm_3way)->Unit(benchmark::kMillisecond)->Repetitions(9)->ReportAggregatesOnly(true);
BENCHMARK(opencv_bm)->Unit(benchmark::kMillisecond)->Repetitions(9)->ReportAggregatesOnly(true);

int main(int argc, char** argv) {
  return ts::perf::run_peer_benchmarks(
      argc, argv, "bench_stereo (cones resized to 720x576, disparities 0..95)",
      {{"ELAS robotics vs SGBM 3-way", "elas_robotics", "opencv_sgbm_3way", "StereoSGBM 3way"},
       {"ELAS middlebury vs SGBM 3-way", "elas_middlebury", "opencv_sgbm_3way", "StereoSGBM 3way"},
       {"ELAS robotics vs BM", "elas_robotics", "opencv_bm", "StereoBM"},
       {"ELAS middlebury vs BM", "elas_middlebury", "opencv_bm", "StereoBM"}});
}
