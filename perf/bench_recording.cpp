// The recording's stereo record: our encoder (io::encode(StereoRecord): two lossless PNGs at level
// 1 with the run-length strategy) against OpenCV's default PNG encoding of the same pair (what a
// recorder calling cv::imencode / cv::imwrite would pay), and the decoders, on the real 720x576
// in-vivo pair of tests/data. Single-threaded.
#include <benchmark/benchmark.h>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <string>
#include <vector>

#include "support/peer_report.hpp"
#include "ts/io/scan_record.hpp"

namespace {

const ts::io::StereoRecord& pair() {
  static const ts::io::StereoRecord p = [] {
    const std::string dir = std::string(TS_TEST_DATA_DIR) + "/tracking/surgt_labelling_invivo/";
    ts::io::StereoRecord r;
    r.left = cv::imread(dir + "left_0000.png");
    r.right = cv::imread(dir + "right_0000.png");
    if (r.left.empty() || r.right.empty()) {
      r.left = cv::Mat(576, 720, CV_8UC3);
      cv::randu(r.left, 0, 255);
      r.right = r.left.clone();
    }
    return r;
  }();
  return p;
}

void ours_encode_pair(benchmark::State& state) {
  cv::setNumThreads(1);
  for (auto _ : state) {
    auto b = ts::io::encode(pair());
    benchmark::DoNotOptimize(b.data());
  }
}

void opencv_png_default_encode_pair(benchmark::State& state) {
  cv::setNumThreads(1);
  std::vector<std::uint8_t> l, r;
  for (auto _ : state) {
    cv::imencode(".png", pair().left, l);
    cv::imencode(".png", pair().right, r);
    benchmark::DoNotOptimize(l.data());
    benchmark::DoNotOptimize(r.data());
  }
}

void ours_decode_pair(benchmark::State& state) {
  cv::setNumThreads(1);
  const auto b = ts::io::encode(pair());
  for (auto _ : state) {
    auto p = ts::io::decode_stereo(b, "bench");
    benchmark::DoNotOptimize(p.left.data);
  }
}

void opencv_png_default_decode_pair(benchmark::State& state) {
  cv::setNumThreads(1);
  std::vector<std::uint8_t> l, r;
  cv::imencode(".png", pair().left, l);
  cv::imencode(".png", pair().right, r);
  for (auto _ : state) {
    cv::Mat a = cv::imdecode(l, cv::IMREAD_COLOR), b = cv::imdecode(r, cv::IMREAD_COLOR);
    benchmark::DoNotOptimize(a.data);
    benchmark::DoNotOptimize(b.data);
  }
}

}  // namespace

BENCHMARK(ours_encode_pair)->Unit(benchmark::kMillisecond)->Repetitions(3)->ReportAggregatesOnly(true);
BENCHMARK(opencv_png_default_encode_pair)->Unit(benchmark::kMillisecond)->Repetitions(3)->ReportAggregatesOnly(true);
BENCHMARK(ours_decode_pair)->Unit(benchmark::kMillisecond)->Repetitions(3)->ReportAggregatesOnly(true);
BENCHMARK(opencv_png_default_decode_pair)->Unit(benchmark::kMillisecond)->Repetitions(3)->ReportAggregatesOnly(true);

int main(int argc, char** argv) {
  return ts::perf::run_peer_benchmarks(argc, argv, "bench_recording",
                                       {{"stereo record encode 720x576 pair", "ours_encode_pair",
                                         "opencv_png_default_encode_pair", "cv::imencode PNG (defaults)"},
                                        {"stereo record decode 720x576 pair", "ours_decode_pair",
                                         "opencv_png_default_decode_pair", "cv::imdecode PNG (defaults)"}});
}
