// bgr_to_gray against OpenCV's cv::cvtColor(COLOR_BGR2GRAY), single-threaded, on the real
// 720x576 endoscope frame of tests/data (the size the pipeline runs at).
#include <benchmark/benchmark.h>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <string>

#include "support/peer_report.hpp"
#include "ts/kernels/color.hpp"

namespace {

const cv::Mat& frame() {
  static const cv::Mat f = [] {
    cv::Mat m = cv::imread(std::string(TS_TEST_DATA_DIR) + "/tracking/surgt_labelling_invivo/left_0000.png");
    if (m.empty()) {
      m = cv::Mat(576, 720, CV_8UC3);
      cv::randu(m, 0, 255);
    }
    return m;
  }();
  return f;
}

using GrayFn = void (*)(ts::ImageView<const std::uint8_t>, ts::ImageView<std::uint8_t>);

void run_ours(benchmark::State& state, GrayFn fn) {
  const cv::Mat& f = frame();
  const ts::ImageView<const std::uint8_t> src(f.data, f.cols, f.rows, static_cast<std::ptrdiff_t>(f.step), 3);
  ts::Image<std::uint8_t> gray(f.cols, f.rows);
  for (auto _ : state) {
    fn(src, gray);
    benchmark::DoNotOptimize(gray.data());
    benchmark::ClobberMemory();
  }
}
void ours_bgr_to_gray(benchmark::State& state) { run_ours(state, &ts::kernels::bgr_to_gray); }
void ours_bgr_to_gray_ref(benchmark::State& state) { run_ours(state, &ts::kernels::bgr_to_gray_ref); }
void opencv_cvtcolor(benchmark::State& state) {
  cv::setNumThreads(1);
  const cv::Mat& f = frame();
  cv::Mat gray(f.rows, f.cols, CV_8UC1);
  for (auto _ : state) {
    cv::cvtColor(f, gray, cv::COLOR_BGR2GRAY);
    benchmark::DoNotOptimize(gray.data);
    benchmark::ClobberMemory();
  }
}

}  // namespace

BENCHMARK(ours_bgr_to_gray)->Unit(benchmark::kMicrosecond)->Repetitions(5)->ReportAggregatesOnly(true);
BENCHMARK(ours_bgr_to_gray_ref)->Unit(benchmark::kMicrosecond)->Repetitions(5)->ReportAggregatesOnly(true);
BENCHMARK(opencv_cvtcolor)->Unit(benchmark::kMicrosecond)->Repetitions(5)->ReportAggregatesOnly(true);

int main(int argc, char** argv) {
  return ts::perf::run_peer_benchmarks(
      argc, argv, "bench_color",
      {{"bgr_to_gray 720x576 (SIMD)", "ours_bgr_to_gray", "opencv_cvtcolor", "cv::cvtColor"},
       {"bgr_to_gray 720x576 (ref)", "ours_bgr_to_gray_ref", "opencv_cvtcolor", "cv::cvtColor"}});
}
