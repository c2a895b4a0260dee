// MedianFlow on 40 ROIs of 20 x 25 px of the real 720x576 in-vivo frame, against OpenCV's legacy
// MedianFlow (opencv_contrib tracking, cv::legacy::TrackerMedianFlow, default parameters) on the same
// boxes and the same warps, in one process, single-threaded.
// Inputs: boxes centred on the 40 strongest ORB keypoints (>= 30 px apart, >= 60 px from the
// border); 40 seeded similarity warps of the frame (t +-4 px, rotation +-3 deg; a point p lies at
// M p in the warped frame), cycled through by the timed loop.
// Timed, ours: grey conversion + pyramid of the current frame + all 40 boxes (the reference frame's
// pyramid is built once, as in a video stream). Timed, peer: update() of 40 trackers (each converts
// and builds its own pyramids: that is how the library works); init() is outside the timing.
// Time per ROI = time per iteration / 40. Counters: epe_median_px / epe_p90_px (|tracked centre - M c|), failures (per
// warp set).
#include <benchmark/benchmark.h>

#include <algorithm>
#include <cmath>
#include <opencv2/core.hpp>
#include <opencv2/features2d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/tracking.hpp>
#include <opencv2/tracking/tracking_legacy.hpp>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include "support/peer_report.hpp"
#include "ts/kernels/color.hpp"
#include "ts/kernels/tracking/median_flow.hpp"

namespace {

using ts::kernels::Box;

struct Scene {
  cv::Mat bgr, gray;
  std::vector<Box> boxes;
  std::vector<cv::Mat> warped;     // BGR
  std::vector<cv::Matx23d> warps;  // p -> M p
};

Scene make_scene(bool large) {
  Scene sc;
  const std::string path = std::string(TS_TEST_DATA_DIR) + "/tracking/surgt_labelling_invivo/left_0000.png";
  sc.bgr = cv::imread(path, cv::IMREAD_COLOR);
  if (sc.bgr.empty()) throw std::runtime_error("cannot read " + path);
  cv::cvtColor(sc.bgr, sc.gray, cv::COLOR_BGR2GRAY);
  std::vector<cv::KeyPoint> kps;
  cv::ORB::create(2000)->detect(sc.gray, kps);
  std::sort(kps.begin(), kps.end(), [](const auto& a, const auto& b) { return a.response > b.response; });
  for (const auto& k : kps) {
    if (k.pt.x < 60 || k.pt.y < 60 || k.pt.x > static_cast<float>(sc.gray.cols - 60) ||
        k.pt.y > static_cast<float>(sc.gray.rows - 60)) {
      continue;
    }
    bool far = true;
    for (const auto& b : sc.boxes) far = far && std::hypot(b.x + 10.0f - k.pt.x, b.y + 12.5f - k.pt.y) >= 30.0f;
    if (far) sc.boxes.push_back({k.pt.x - 10.0f, k.pt.y - 12.5f, 20.0f, 25.0f});
    if (sc.boxes.size() == 40) break;
  }
  std::mt19937 rng(large ? 2 : 1);
  const double tm = large ? 12.0 : 4.0, rm = large ? 8.0 : 3.0;
  std::uniform_real_distribution<double> t(-tm, tm), rot(-rm, rm), scale(0.95, 1.05);
  for (int i = 0; i < 40; ++i) {
    const double s = large ? scale(rng) : 1.0;
    cv::Mat m = cv::getRotationMatrix2D(cv::Point2f(360.0f, 288.0f), rot(rng), s);
    m.at<double>(0, 2) += t(rng);
    m.at<double>(1, 2) += t(rng);
    cv::Mat out;
    cv::warpAffine(sc.bgr, out, m, sc.bgr.size(), cv::INTER_LINEAR, cv::BORDER_REFLECT_101);
    sc.warped.push_back(out);
    sc.warps.emplace_back(m);
  }
  return sc;
}

// large = false: t +-4 px, rotation +-3 deg; true: t +-12 px, rotation +-8 deg, scale 0.95..1.05
// (the anchor's conditions C0 and C3).
const Scene& scene(bool large) {
  static const Scene small_warps = make_scene(false), large_warps = make_scene(true);
  return large ? large_warps : small_warps;
}

struct Accuracy {
  std::vector<double> epe;
  int failures = 0;
  void add(const cv::Matx23d& m, const Box& in, bool ok, double x, double y, double w, double h) {
    if (!ok) {
      ++failures;
      return;
    }
    const double cx = static_cast<double>(in.x) + static_cast<double>(in.w) / 2.0;
    const double cy = static_cast<double>(in.y) + static_cast<double>(in.h) / 2.0;
    const double gx = m(0, 0) * cx + m(0, 1) * cy + m(0, 2), gy = m(1, 0) * cx + m(1, 1) * cy + m(1, 2);
    epe.push_back(std::hypot(x + w / 2.0 - gx, y + h / 2.0 - gy));
  }
  void report(benchmark::State& state, double rois) {
    std::sort(epe.begin(), epe.end());
    state.counters["epe_median_px"] = epe.empty() ? -1.0 : epe[epe.size() / 2];
    state.counters["epe_p90_px"] = epe.empty() ? -1.0 : epe[epe.size() * 9 / 10];
    state.counters["failures"] = failures;
    state.counters["rois"] = rois;
  }
};

template <typename V>
auto view_of(const cv::Mat& m) {
  return ts::ImageView<V>(reinterpret_cast<V*>(m.data), m.cols, m.rows, static_cast<std::ptrdiff_t>(m.step),
                          m.channels());
}

void ours_median_flow(benchmark::State& state, bool large) {
  const Scene& sc = scene(large);
  ts::kernels::MedianFlow mf;
  ts::kernels::Pyramid ref, cur;
  ref.build(view_of<const std::uint8_t>(sc.gray));
  ts::Image<std::uint8_t> gray(sc.gray.cols, sc.gray.rows);
  std::vector<ts::kernels::MedianFlowResult> out(sc.boxes.size());
  Accuracy acc;
  std::size_t k = 0;
  for (auto _ : state) {
    const std::size_t w = k % sc.warped.size();
    ts::kernels::bgr_to_gray(view_of<const std::uint8_t>(sc.warped[w]), gray.view());
    cur.build(gray.cview());
    mf.track(ref, cur, sc.boxes, out);
    if (k < sc.warped.size()) {
      for (std::size_t i = 0; i < out.size(); ++i) {
        const Box& b = out[i].box;
        acc.add(sc.warps[w], sc.boxes[i], out[i].ok, b.x, b.y, b.w, b.h);
      }
    }
    ++k;
    benchmark::DoNotOptimize(out.data());
  }
  acc.report(state, static_cast<double>(sc.boxes.size()));
}

void opencv_median_flow(benchmark::State& state, bool large) {
  cv::setNumThreads(1);
  const Scene& sc = scene(large);
  std::vector<cv::Ptr<cv::legacy::TrackerMedianFlow>> trackers(sc.boxes.size());
  Accuracy acc;
  std::size_t k = 0;
  for (auto _ : state) {
    state.PauseTiming();
    for (std::size_t i = 0; i < sc.boxes.size(); ++i) {
      trackers[i] = cv::legacy::TrackerMedianFlow::create();
      const Box& b = sc.boxes[i];
      trackers[i]->init(sc.bgr, cv::Rect2d(b.x, b.y, b.w, b.h));
    }
    const std::size_t w = k % sc.warped.size();
    state.ResumeTiming();
    for (std::size_t i = 0; i < sc.boxes.size(); ++i) {
      cv::Rect2d r;
      const bool ok = trackers[i]->update(sc.warped[w], r);
      if (k < sc.warped.size()) acc.add(sc.warps[w], sc.boxes[i], ok, r.x, r.y, r.width, r.height);
    }
    ++k;
  }
  acc.report(state, static_cast<double>(sc.boxes.size()));
}

}  // namespace

BENCHMARK_CAPTURE(ours_median_flow, small, false)
    ->Unit(benchmark::kMillisecond)
    ->MinTime(1.0)
    ->Repetitions(3)
    ->ReportAggregatesOnly(true);
BENCHMARK_CAPTURE(opencv_median_flow, small, false)
    ->Unit(benchmark::kMillisecond)
    ->MinTime(2.0)
    ->Repetitions(3)
    ->ReportAggregatesOnly(true);
BENCHMARK_CAPTURE(ours_median_flow, large, true)
    ->Unit(benchmark::kMillisecond)
    ->MinTime(1.0)
    ->Repetitions(3)
    ->ReportAggregatesOnly(true);
BENCHMARK_CAPTURE(opencv_median_flow, large, true)
    ->Unit(benchmark::kMillisecond)
    ->MinTime(2.0)
    ->Repetitions(3)
    ->ReportAggregatesOnly(true);

int main(int argc, char** argv) {
  return ts::perf::run_peer_benchmarks(argc, argv, "bench_tracking",
                                       {{"MedianFlow 40 ROIs, small warps", "ours_median_flow/small",
                                         "opencv_median_flow/small", "cv::legacy::MedianFlow"},
                                        {"MedianFlow 40 ROIs, large warps", "ours_median_flow/large",
                                         "opencv_median_flow/large", "cv::legacy::MedianFlow"}});
}
