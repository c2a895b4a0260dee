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
#include <opencv2/calib3d.hpp>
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
#include "ts/control/marker_tracker.hpp"
#include "ts/control/tissue_tracker.hpp"
#include "ts/hal/mock/bench_world.hpp"
#include "ts/kernels/color.hpp"
#include "ts/kernels/geometry/cloud.hpp"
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
        acc.add(sc.warps[w], sc.boxes[i], out[i].ok, static_cast<double>(b.x), static_cast<double>(b.y),
                static_cast<double>(b.w), static_cast<double>(b.h));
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
      trackers[i]->init(sc.bgr, cv::Rect2d(static_cast<double>(b.x), static_cast<double>(b.y), static_cast<double>(b.w),
                                           static_cast<double>(b.h)));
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

// ---- The whole tissue tracking step (paper Fig. 3) on bench-world frames ----------------------
// 40 frames of the phantom under free-form motion (25 Hz) with exact clouds, played back and forth
// so the motion stays continuous. Ours: TissueTracker::update (segmentation, 30 ROIs of MedianFlow,
// occlusion + histogram + ORB checks, RANSAC-Kabsch, re-initialisation). Peer: the same step built
// from OpenCV parts: cvtColor(HSV) + inRange, 30 cv::legacy::TrackerMedianFlow updates, per ROI
// countNonZero + calcHist/compareHist + ORB compute at the centre, cv::estimateAffine3D (RANSAC).
struct Sequence {
  std::vector<cv::Mat> bgr;
  std::vector<ts::Image<float>> cloud;
  ts::kernels::RectifiedCamera camera;
};

const Sequence& sequence() {
  static const Sequence seq = [] {
    Sequence q;
    ts::hal::mock::BenchConfig c;
    c.motion = {ts::hal::MotionKind::free_form, ts::hal::Axis::x, 5};
    c.texture = std::string(TS_TEST_DATA_DIR) + "/tracking/surgt_labelling_invivo/left_0000.png";
    ts::hal::mock::BenchWorld world(c);
    q.camera = c.rig.camera;
    ts::hal::mock::RenderedPair pair;
    for (int k = 0; k < 40; ++k) {
      world.render(0.04 * k, static_cast<std::uint64_t>(k), pair);
      q.bgr.push_back(pair.left.clone());
      ts::Image<float> xyz(720, 576, 3);
      const cv::Mat& d = pair.disparity_left_px;
      ts::kernels::reproject(
          ts::ImageView<const float>(d.ptr<float>(), d.cols, d.rows, static_cast<std::ptrdiff_t>(d.step)), q.camera,
          xyz.view());
      q.cloud.push_back(std::move(xyz));
    }
    return q;
  }();
  return seq;
}

// Frames 1, 2, ..., 39, 38, ..., 1, 0, 1, ... : continuous motion for any iteration count.
std::size_t ping_pong(std::size_t k, std::size_t n) {
  const std::size_t period = 2 * (n - 1);
  const std::size_t m = (k + 1) % period;
  return m < n ? m : period - m;
}

void ours_tissue_step(benchmark::State& state) {
  const Sequence& q = sequence();
  ts::control::TissueTracker tracker(q.camera);
  tracker.init(view_of<const std::uint8_t>(q.bgr[0]), q.cloud[0].cview());
  std::size_t k = 0;
  double tracked = 0, n = 0;
  for (auto _ : state) {
    const std::size_t f = ping_pong(k++, q.bgr.size());
    const auto e = tracker.update(view_of<const std::uint8_t>(q.bgr[f]), q.cloud[f].cview());
    tracked += e.T_now_init ? 1.0 : 0.0;
    n += 1.0;
  }
  state.counters["pose_fraction"] = tracked / n;
}

void opencv_tissue_step(benchmark::State& state) {
  cv::setNumThreads(1);
  const Sequence& q = sequence();
  // ROIs where ours puts them.
  ts::control::TissueTracker placer(q.camera);
  placer.init(view_of<const std::uint8_t>(q.bgr[0]), q.cloud[0].cview());
  const auto orb = cv::ORB::create(1500, 1.2f, 1, 31, 0, 2, cv::ORB::HARRIS_SCORE, 31, 12);
  std::vector<cv::Ptr<cv::legacy::TrackerMedianFlow>> mf;
  std::vector<cv::Rect2d> boxes;
  std::vector<cv::Point3f> initial;
  for (const auto& r : placer.rois()) {
    boxes.emplace_back(r.box.x, r.box.y, r.box.w, r.box.h);
    mf.push_back(cv::legacy::TrackerMedianFlow::create());
    mf.back()->init(q.bgr[0], boxes.back());
    initial.emplace_back(static_cast<float>(r.initial_point_C.x()), static_cast<float>(r.initial_point_C.y()),
                         static_cast<float>(r.initial_point_C.z()));
  }
  cv::Mat hsv, mask, gray, hist, out, inliers, desc;
  const int channels = 0, bins = 32;
  const float range[] = {0, 256};
  const float* ranges[] = {range};
  std::size_t k = 0;
  double tracked = 0, n = 0;
  for (auto _ : state) {
    const std::size_t f = ping_pong(k++, q.bgr.size());
    const cv::Mat& img = q.bgr[f];
    cv::cvtColor(img, hsv, cv::COLOR_BGR2HSV);
    cv::Mat lo, hi;
    cv::inRange(hsv, cv::Scalar(135, 40, 40), cv::Scalar(179, 255, 255), lo);
    cv::inRange(hsv, cv::Scalar(0, 40, 40), cv::Scalar(15, 255, 255), hi);
    mask = lo | hi;
    cv::cvtColor(img, gray, cv::COLOR_BGR2GRAY);
    std::vector<cv::Point3f> src, dst;
    for (std::size_t i = 0; i < mf.size(); ++i) {
      if (!mf[i]->update(img, boxes[i])) continue;
      const cv::Rect roi = cv::Rect(boxes[i]) & cv::Rect(0, 0, img.cols, img.rows);
      if (roi.area() == 0) continue;
      benchmark::DoNotOptimize(cv::countNonZero(mask(roi)));
      const cv::Mat patch = gray(roi);
      cv::calcHist(&patch, 1, &channels, cv::Mat(), hist, 1, &bins, ranges);
      benchmark::DoNotOptimize(cv::compareHist(hist, hist, cv::HISTCMP_CORREL));
      const cv::Point c(roi.x + roi.width / 2, roi.y + roi.height / 2);
      const cv::Rect crop = cv::Rect(c.x - 36, c.y - 36, 73, 73) & cv::Rect(0, 0, img.cols, img.rows);
      std::vector<cv::KeyPoint> kp{
          cv::KeyPoint(cv::Point2f(static_cast<float>(c.x - crop.x), static_cast<float>(c.y - crop.y)), 31.0f, 0.0f)};
      orb->compute(gray(crop), kp, desc);
      const float* p = q.cloud[f].cview().row(c.y) + 3 * c.x;
      if (!std::isfinite(p[2])) continue;
      src.push_back(initial[i]);
      dst.emplace_back(p[0], p[1], p[2]);
    }
    if (src.size() >= 4 && cv::estimateAffine3D(src, dst, out, inliers, 1.5e-3, 0.99) != 0) tracked += 1.0;
    n += 1.0;
  }
  state.counters["pose_fraction"] = tracked / n;
}

// ---- KeyDot marker detection (paper Sec. III-B) on bench-world frames -------------------------
// 40 frames of the probe swinging (+-25 deg, +-4 mm) over the tissue, with sensor noise. Ours:
// MarkerTracker::update while tracking (window around the last pose) and with a full search every
// frame. Peer: cv::findCirclesGrid (asymmetric grid, 7 x 3) on the same frames: OpenCV 4.6 cannot
// find a 3-row asymmetric grid (tracking_anchor.md section 5), so its found fraction is 0 and
// its time is what the search costs.
struct MarkerFrames {
  std::vector<cv::Mat> grey;
  ts::kernels::RectifiedCamera camera;
};

const MarkerFrames& marker_frames() {
  static const MarkerFrames mf = [] {
    MarkerFrames m;
    ts::hal::mock::BenchConfig c;
    c.motion = {ts::hal::MotionKind::still, ts::hal::Axis::x, 1};
    c.texture = std::string(TS_TEST_DATA_DIR) + "/tracking/surgt_labelling_invivo/left_0000.png";
    ts::hal::mock::BenchWorld world(c);
    m.camera = c.rig.camera;
    const ts::Pose M0 = c.C_T_M;
    world.set_probe_source([M0](double t) {
      return M0 * ts::make_pose(ts::Vec3(1.0, 0.3, 0.0), ts::deg_to_rad(25.0) * std::sin(t),
                                ts::Vec3(0.004 * std::sin(2 * t), 0.003 * std::cos(t), 0.0));
    });
    ts::hal::mock::RenderedPair pair;
    for (int k = 0; k < 40; ++k) {
      world.render(0.04 * k, static_cast<std::uint64_t>(k), pair);
      cv::Mat g;
      cv::cvtColor(pair.left, g, cv::COLOR_BGR2GRAY);
      m.grey.push_back(g);
    }
    return m;
  }();
  return mf;
}

void ours_marker(benchmark::State& state, bool full_search) {
  const MarkerFrames& m = marker_frames();
  ts::control::MarkerTracker tracker(m.camera);
  std::size_t k = 0;
  double found = 0, n = 0;
  for (auto _ : state) {
    const std::size_t f = ping_pong(k++, m.grey.size());
    if (full_search) tracker.reset();
    const auto e = tracker.update(view_of<const std::uint8_t>(m.grey[f]), static_cast<std::int64_t>(k));
    found += e.found ? 1.0 : 0.0;
    n += 1.0;
  }
  state.counters["found_fraction"] = found / n;
}

void opencv_circles_grid(benchmark::State& state) {
  cv::setNumThreads(1);
  const MarkerFrames& m = marker_frames();
  std::size_t k = 0;
  double found = 0, n = 0;
  std::vector<cv::Point2f> centres;
  for (auto _ : state) {
    const std::size_t f = ping_pong(k++, m.grey.size());
    found += cv::findCirclesGrid(m.grey[f], cv::Size(7, 3), centres, cv::CALIB_CB_ASYMMETRIC_GRID) ? 1.0 : 0.0;
    n += 1.0;
  }
  state.counters["found_fraction"] = found / n;
}

}  // namespace

BENCHMARK_CAPTURE(ours_marker, tracking, false)
    ->Unit(benchmark::kMillisecond)
    ->MinTime(1.0)
    ->Repetitions(3)
    ->ReportAggregatesOnly(true);
BENCHMARK_CAPTURE(ours_marker, full, true)
    ->Unit(benchmark::kMillisecond)
    ->MinTime(1.0)
    ->Repetitions(3)
    ->ReportAggregatesOnly(true);
BENCHMARK(opencv_circles_grid)->Unit(benchmark::kMillisecond)->MinTime(1.0)->Repetitions(3)->ReportAggregatesOnly(true);
BENCHMARK(ours_tissue_step)->Unit(benchmark::kMillisecond)->MinTime(1.0)->Repetitions(3)->ReportAggregatesOnly(true);
BENCHMARK(opencv_tissue_step)->Unit(benchmark::kMillisecond)->MinTime(2.0)->Repetitions(3)->ReportAggregatesOnly(true);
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
  return ts::perf::run_peer_benchmarks(
      argc, argv, "bench_tracking",
      {{"MedianFlow 40 ROIs, small warps", "ours_median_flow/small", "opencv_median_flow/small",
        "cv::legacy::MedianFlow"},
       {"MedianFlow 40 ROIs, large warps", "ours_median_flow/large", "opencv_median_flow/large",
        "cv::legacy::MedianFlow"},
       {"tissue step, 30 ROIs (Fig. 3)", "ours_tissue_step", "opencv_tissue_step", "OpenCV parts"},
       {"KeyDot marker, tracking", "ours_marker/tracking", "opencv_circles_grid", "cv::findCirclesGrid"},
       {"KeyDot marker, full search", "ours_marker/full", "opencv_circles_grid", "cv::findCirclesGrid"}});
}
