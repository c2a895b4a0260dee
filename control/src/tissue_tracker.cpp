#include "ts/control/tissue_tracker.hpp"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <limits>
#include <opencv2/imgproc.hpp>
#include <stdexcept>
#include <string>

#include "ts/kernels/color.hpp"

namespace ts::control {

const char* to_string(RoiState s) noexcept {
  switch (s) {
    case RoiState::active:
      return "active";
    case RoiState::stopped:
      return "stopped";
    case RoiState::reinitialised:
      return "reinitialised";
  }
  return "?";
}

const char* to_string(StopReason r) noexcept {
  switch (r) {
    case StopReason::none:
      return "none";
    case StopReason::flow_failed:
      return "flow_failed";
    case StopReason::occluded:
      return "occluded";
    case StopReason::histogram:
      return "histogram";
    case StopReason::orb:
      return "orb";
    case StopReason::outlier:
      return "outlier";
    case StopReason::left_image:
      return "left_image";
  }
  return "?";
}

const char* to_string(TrackState s) noexcept {
  switch (s) {
    case TrackState::uninitialised:
      return "uninitialised";
    case TrackState::tracking:
      return "tracking";
    case TrackState::degraded:
      return "degraded";
    case TrackState::lost:
      return "lost";
  }
  return "?";
}

namespace {

// ORB patch (31) plus the margin ORB keeps from a crop's border (edgeThreshold 31): a crop of
// +-kOrbHalf px around the ROI centre holds everything one descriptor reads.
constexpr int kOrbHalf = 36;

cv::Mat mat_of(ImageView<const std::uint8_t> v) {
  return cv::Mat(v.height(), v.width(), CV_8UC(v.channels()), const_cast<std::uint8_t*>(v.data()),
                 static_cast<std::size_t>(v.stride_bytes()));
}

void check_range(bool ok, const std::string& what) {
  if (!ok) throw std::invalid_argument("TissueTracker: " + what);
}

}  // namespace

TissueTracker::TissueTracker(const kernels::RectifiedCamera& camera, TissueTrackerParams params)
    : cam_(camera),
      p_(params),
      mf_(params.median_flow, static_cast<std::size_t>(std::max(params.rois, 1))),
      prev_(params.median_flow.lk.max_level),
      cur_(params.median_flow.lk.max_level) {
  check_range(camera.f_px > 0.0f && std::isfinite(camera.cx) && std::isfinite(camera.cy),
              "the camera needs f_px > 0 and a finite principal point");
  check_range(p_.rois >= 3 && p_.rois <= 200, "rois must be in [3, 200]");
  check_range(p_.roi_width >= 8 && p_.roi_height >= 8, "ROIs must be at least 8 x 8 px");
  check_range(p_.border_px >= kOrbHalf, "border_px must be >= " + std::to_string(kOrbHalf) + " (the ORB patch)");
  check_range(p_.min_tissue_fraction >= 0.0f && p_.min_tissue_fraction <= 1.0f, "min_tissue_fraction in [0, 1]");
  check_range(p_.min_histogram_correlation >= -1.0f && p_.min_histogram_correlation <= 1.0f,
              "min_histogram_correlation in [-1, 1]");
  check_range(p_.histogram_bins >= 2 && p_.histogram_bins <= 256, "histogram_bins in [2, 256]");
  check_range(p_.max_orb_distance >= 0 && p_.max_orb_distance <= 256, "max_orb_distance in [0, 256]");
  check_range(p_.cloud_window >= 1 && p_.cloud_window <= 15 && p_.cloud_window % 2 == 1,
              "cloud_window must be odd and in [1, 15]");
  check_range(p_.min_cloud_points >= 1 && p_.min_cloud_points <= p_.cloud_window * p_.cloud_window,
              "min_cloud_points in [1, cloud_window^2]");
  check_range(p_.min_pose_rois >= 3, "min_pose_rois must be >= 3");
  check_range(p_.max_outlier_frames >= 1, "max_outlier_frames must be >= 1");
  // Upright descriptors on one level: ROIs have a fixed size and the tissue rotates by a few degrees.
  orb_ = cv::ORB::create(1500, 1.2f, 1, 31, 0, 2, cv::ORB::HARRIS_SCORE, 31, 12);
  const auto n = static_cast<std::size_t>(p_.rois);
  rois_.reserve(n);
  refs_.reserve(n);
  boxes_.reserve(n);
  flow_.reserve(n);
  src_.reserve(n);
  dst_.reserve(n);
  hist_tmp_.resize(static_cast<std::size_t>(p_.histogram_bins));
}

bool TissueTracker::check_stereo(const StereoGray& stereo, ImageView<const std::uint8_t> bgr, std::string& why) {
  if (stereo.left.empty() && stereo.right.empty()) return true;
  for (const auto& [im, name] : {std::pair{stereo.left, "left"}, std::pair{stereo.right, "right"}}) {
    if (im.channels() != 1 || im.width() != bgr.width() || im.height() != bgr.height()) {
      why = std::string("the ") + name + " grey image for the depth refinement (" + std::to_string(im.width()) + "x" +
            std::to_string(im.height()) + "x" + std::to_string(im.channels()) + ") does not match the " +
            std::to_string(bgr.width()) + "x" + std::to_string(bgr.height()) + " image";
      return false;
    }
  }
  return true;
}

bool TissueTracker::check_frame(ImageView<const std::uint8_t> bgr, ImageView<const float> cloud,
                                std::string& why) const {
  if (bgr.empty() || bgr.channels() != 3) {
    why = "the image is empty or not 3-channel BGR (" + std::to_string(bgr.width()) + "x" +
          std::to_string(bgr.height()) + "x" + std::to_string(bgr.channels()) + ")";
    return false;
  }
  if (cloud.channels() != 3 || cloud.width() != bgr.width() || cloud.height() != bgr.height()) {
    why = "the point cloud (" + std::to_string(cloud.width()) + "x" + std::to_string(cloud.height()) + "x" +
          std::to_string(cloud.channels()) + ") does not match the " + std::to_string(bgr.width()) + "x" +
          std::to_string(bgr.height()) + " image";
    return false;
  }
  if (initialised_ && (bgr.width() != width_ || bgr.height() != height_)) {
    why = "the frame is " + std::to_string(bgr.width()) + "x" + std::to_string(bgr.height()) +
          " but the tracker was initialised on " + std::to_string(width_) + "x" + std::to_string(height_);
    return false;
  }
  if (bgr.width() < 2 * p_.border_px + p_.roi_width || bgr.height() < 2 * p_.border_px + p_.roi_height) {
    why = "the frame is " + std::to_string(bgr.width()) + "x" + std::to_string(bgr.height()) + ", too small for ROIs " +
          std::to_string(p_.border_px) + " px from the border";
    return false;
  }
  return true;
}

void TissueTracker::prepare(ImageView<const std::uint8_t> bgr) {
  if (gray_.width() != bgr.width() || gray_.height() != bgr.height()) {
    gray_.reset(bgr.width(), bgr.height());
    mask_.reset(bgr.width(), bgr.height());
  }
  kernels::bgr_to_gray(bgr, gray_.view());
  kernels::hsv_mask(bgr, p_.tissue, mask_.view());
  cur_.build(gray_.cview());
}

bool TissueTracker::box_inside(const kernels::Box& b) const {
  const float cx = b.x + 0.5f * b.w, cy = b.y + 0.5f * b.h;
  const auto border = static_cast<float>(p_.border_px);
  return std::isfinite(cx) && std::isfinite(cy) && cx >= border && cy >= border &&
         cx < static_cast<float>(width_) - border && cy < static_cast<float>(height_) - border && b.x >= 0.0f &&
         b.y >= 0.0f && b.x + b.w <= static_cast<float>(width_) && b.y + b.h <= static_cast<float>(height_);
}

std::optional<Vec3> TissueTracker::centre_point(ImageView<const float> cloud, const StereoGray& stereo, float cx,
                                                float cy) const {
  auto p = kernels::surface_point(cloud, cam_, cx, cy, p_.cloud_window, p_.min_cloud_points);
  if (!p || !p_.refine_depth || stereo.left.empty() || stereo.right.empty()) return p;
  const float fb = cam_.f_px * cam_.baseline_m;
  const float d0 = fb / static_cast<float>(p->z()) - cam_.doffs;
  const auto r = kernels::stereo::refine_disparity(stereo.left, stereo.right, cx, cy, d0, p_.refine);
  if (!r || !(r->disparity + cam_.doffs > 0.0f)) return std::nullopt;
  // Back-projected as kernels::reproject does it, through the centre's ray.
  const float z = fb / (r->disparity + cam_.doffs);
  return Vec3(static_cast<double>((cx - cam_.cx) * z / cam_.f_px), static_cast<double>((cy - cam_.cy) * z / cam_.f_px),
              static_cast<double>(z));
}

bool TissueTracker::descriptor_at(float cx, float cy, cv::Mat& out) {
  const int u = static_cast<int>(std::floor(cx)), v = static_cast<int>(std::floor(cy));
  if (u - kOrbHalf < 0 || v - kOrbHalf < 0 || u + kOrbHalf >= width_ || v + kOrbHalf >= height_) return false;
  const cv::Mat crop = mat_of(gray_.cview())(cv::Rect(u - kOrbHalf, v - kOrbHalf, 2 * kOrbHalf + 1, 2 * kOrbHalf + 1));
  std::vector<cv::KeyPoint> kp{cv::KeyPoint(cv::Point2f(static_cast<float>(kOrbHalf) + (cx - static_cast<float>(u)),
                                                        static_cast<float>(kOrbHalf) + (cy - static_cast<float>(v))),
                                            31.0f, 0.0f)};
  orb_->compute(crop, kp, out);
  return kp.size() == 1 && out.rows == 1;
}

StopReason TissueTracker::appearance(std::size_t i, const kernels::Box& box, RoiReport& r) {
  const int x = std::clamp(static_cast<int>(std::lround(box.x)), 0, width_ - 1);
  const int y = std::clamp(static_cast<int>(std::lround(box.y)), 0, height_ - 1);
  const int w = std::clamp(static_cast<int>(std::lround(box.w)), 1, width_ - x);
  const int h = std::clamp(static_cast<int>(std::lround(box.h)), 1, height_ - y);
  r.tissue_fraction = kernels::mask_fraction(mask_.cview().sub(x, y, w, h));
  if (r.tissue_fraction < p_.min_tissue_fraction) return StopReason::occluded;
  kernels::gray_histogram(gray_.cview().sub(x, y, w, h), hist_tmp_);
  r.histogram_correlation = kernels::histogram_correlation(hist_tmp_, refs_[i].histogram);
  if (r.histogram_correlation < p_.min_histogram_correlation) return StopReason::histogram;
  cv::Mat d;
  if (!descriptor_at(box.x + 0.5f * box.w, box.y + 0.5f * box.h, d)) return StopReason::left_image;
  r.orb_distance = static_cast<int>(cv::norm(d, refs_[i].descriptor, cv::NORM_HAMMING));
  if (r.orb_distance > p_.max_orb_distance) return StopReason::orb;
  return StopReason::none;
}

TissueEstimate TissueTracker::init(ImageView<const std::uint8_t> bgr, ImageView<const float> cloud, StereoGray stereo) {
  const auto t0 = std::chrono::steady_clock::now();
  TissueEstimate est;
  est.state = TrackState::lost;
  initialised_ = false;
  rois_.clear();
  refs_.clear();
  outlier_frames_.clear();
  if (!check_frame(bgr, cloud, est.reason) || !check_stereo(stereo, bgr, est.reason)) return est;
  width_ = bgr.width();
  height_ = bgr.height();
  prepare(bgr);
  // Candidate features on tissue, strongest first.
  std::vector<cv::KeyPoint> kps;
  orb_->detect(mat_of(gray_.cview()), kps, mat_of(mask_.cview()));
  std::stable_sort(kps.begin(), kps.end(), [](const auto& a, const auto& b) { return a.response > b.response; });
  const auto spacing2 = p_.min_spacing_px * p_.min_spacing_px;
  for (const auto& k : kps) {
    if (static_cast<int>(rois_.size()) == p_.rois) break;
    const kernels::Box box{k.pt.x - 0.5f * static_cast<float>(p_.roi_width),
                           k.pt.y - 0.5f * static_cast<float>(p_.roi_height), static_cast<float>(p_.roi_width),
                           static_cast<float>(p_.roi_height)};
    if (!box_inside(box)) continue;
    bool far = true;
    for (const auto& r : rois_) {
      const float dx = r.box.x - box.x, dy = r.box.y - box.y;
      far = far && dx * dx + dy * dy >= spacing2;
    }
    if (!far) continue;
    const auto point = centre_point(cloud, stereo, k.pt.x, k.pt.y);
    if (!point) continue;
    Reference ref;
    ref.histogram.resize(static_cast<std::size_t>(p_.histogram_bins));
    RoiReport r;
    r.box = box;
    const int x = static_cast<int>(std::lround(box.x)), y = static_cast<int>(std::lround(box.y));
    r.tissue_fraction = kernels::mask_fraction(mask_.cview().sub(x, y, p_.roi_width, p_.roi_height));
    if (r.tissue_fraction < p_.min_tissue_fraction) continue;
    kernels::gray_histogram(gray_.cview().sub(x, y, p_.roi_width, p_.roi_height), ref.histogram);
    if (!descriptor_at(k.pt.x, k.pt.y, ref.descriptor)) continue;
    ref.descriptor = ref.descriptor.clone();
    r.histogram_correlation = 1.0f;
    r.initial_point_C = *point;
    r.point_C = *point;
    r.inlier = true;
    rois_.push_back(r);
    refs_.push_back(std::move(ref));
  }
  outlier_frames_.assign(rois_.size(), 0);
  if (static_cast<int>(rois_.size()) < p_.min_pose_rois) {
    est.reason = "only " + std::to_string(rois_.size()) + " distinctive tissue ROIs with a 3-D point (need " +
                 std::to_string(p_.min_pose_rois) + "): check the tissue HSV range and the point cloud";
    rois_.clear();
    refs_.clear();
    return est;
  }
  std::swap(prev_, cur_);
  initialised_ = true;
  last_pose_ = Pose::Identity();
  est.state = static_cast<float>(rois_.size()) < p_.degraded_fraction * static_cast<float>(p_.rois)
                  ? TrackState::degraded
                  : TrackState::tracking;
  if (est.state == TrackState::degraded) {
    est.reason = "only " + std::to_string(rois_.size()) + " of " + std::to_string(p_.rois) + " ROIs could be placed";
  }
  est.T_now_init = Pose::Identity();
  est.active = static_cast<int>(rois_.size());
  est.inliers = est.active;
  est.step_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  return est;
}

TissueEstimate TissueTracker::update(ImageView<const std::uint8_t> bgr, ImageView<const float> cloud,
                                     StereoGray stereo) {
  const auto t0 = std::chrono::steady_clock::now();
  TissueEstimate est;
  if (!initialised_) {
    est.reason = "not initialised (call init() on a reference frame first)";
    return est;
  }
  est.state = TrackState::lost;
  auto finish = [&]() -> TissueEstimate& {
    for (const auto& r : rois_) {
      est.active += r.state == RoiState::stopped ? 0 : 1;
      est.stopped += r.state == RoiState::stopped ? 1 : 0;
      est.reinitialised += r.state == RoiState::reinitialised ? 1 : 0;
    }
    est.step_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    return est;
  };
  if (!check_frame(bgr, cloud, est.reason) || !check_stereo(stereo, bgr, est.reason)) return finish();
  for (auto& r : rois_) {
    if (r.state == RoiState::reinitialised) r.state = RoiState::active;
    r.inlier = false;
    r.point_C.reset();
  }
  prepare(bgr);

  // II. MedianFlow, previous -> current frame, on the active ROIs.
  boxes_.clear();
  flow_index_.clear();
  for (std::size_t i = 0; i < rois_.size(); ++i) {
    if (rois_[i].state != RoiState::active) continue;
    boxes_.push_back(rois_[i].box);
    flow_index_.push_back(i);
  }
  flow_.resize(boxes_.size());
  mf_.track(prev_, cur_, boxes_, flow_);
  // III. Occlusion and appearance checks; 3-D points.
  for (std::size_t k = 0; k < flow_index_.size(); ++k) {
    const std::size_t i = flow_index_[k];
    RoiReport& r = rois_[i];
    StopReason why = StopReason::none;
    if (!flow_[k].ok) {
      why = StopReason::flow_failed;
    } else if (!box_inside(flow_[k].box)) {
      why = StopReason::left_image;
    } else {
      why = appearance(i, flow_[k].box, r);
    }
    if (why != StopReason::none) {
      r.state = RoiState::stopped;
      r.reason = why;
      continue;
    }
    r.box = flow_[k].box;
    r.point_C = centre_point(cloud, stereo, r.box.x + 0.5f * r.box.w, r.box.y + 0.5f * r.box.h);
  }
  // IV. RANSAC over (initial, current) ROI-centre points.
  src_.clear();
  dst_.clear();
  corr_index_.clear();
  for (std::size_t i = 0; i < rois_.size(); ++i) {
    if (rois_[i].state != RoiState::active || !rois_[i].point_C) continue;
    src_.push_back(rois_[i].initial_point_C);
    dst_.push_back(*rois_[i].point_C);
    corr_index_.push_back(i);
  }
  std::optional<Pose> pose;
  if (static_cast<int>(src_.size()) >= p_.min_pose_rois) {
    inlier_.assign(src_.size(), 0);
    const auto fit = kernels::ransac_rigid(src_, dst_, p_.ransac, inlier_);
    if (fit.ok && fit.T.matrix().allFinite() && fit.inliers >= p_.min_pose_rois) {
      pose = fit.T;
      est.inliers = fit.inliers;
      est.rms_m = fit.rms_m;
      for (std::size_t k = 0; k < corr_index_.size(); ++k) {
        RoiReport& r = rois_[corr_index_[k]];
        int& bad = outlier_frames_[corr_index_[k]];
        r.inlier = inlier_[k] != 0;
        bad = r.inlier ? 0 : bad + 1;
        if (bad >= p_.max_outlier_frames) {
          r.state = RoiState::stopped;
          r.reason = StopReason::outlier;
          r.inlier = false;
          bad = 0;
        }
      }
    } else {
      est.reason = "RANSAC found no rigid motion shared by " + std::to_string(p_.min_pose_rois) + " ROIs";
    }
  } else {
    est.reason = "only " + std::to_string(src_.size()) + " active ROIs with a 3-D point (need " +
                 std::to_string(p_.min_pose_rois) + ")";
  }
  if (pose) last_pose_ = *pose;

  // V. Re-initialise stopped ROIs where K M p0 lands, if they look like their reference there.
  const Pose& M = pose ? *pose : last_pose_;
  for (std::size_t i = 0; i < rois_.size(); ++i) {
    RoiReport& r = rois_[i];
    if (r.state != RoiState::stopped) continue;
    const Vec3 p = M * r.initial_point_C;
    if (!(p.z() > 0.0)) continue;
    const double u = static_cast<double>(cam_.f_px) * p.x() / p.z() + static_cast<double>(cam_.cx);
    const double v = static_cast<double>(cam_.f_px) * p.y() / p.z() + static_cast<double>(cam_.cy);
    const kernels::Box box{static_cast<float>(u) - 0.5f * static_cast<float>(p_.roi_width),
                           static_cast<float>(v) - 0.5f * static_cast<float>(p_.roi_height),
                           static_cast<float>(p_.roi_width), static_cast<float>(p_.roi_height)};
    if (!box_inside(box)) continue;
    RoiReport trial = r;
    if (appearance(i, box, trial) != StopReason::none) {
      r.tissue_fraction = trial.tissue_fraction;
      r.histogram_correlation = trial.histogram_correlation;
      r.orb_distance = trial.orb_distance;
      continue;
    }
    r = trial;
    r.box = box;
    r.state = RoiState::reinitialised;
    r.reason = StopReason::none;
    outlier_frames_[i] = 0;
  }
  std::swap(prev_, cur_);

  if (pose) {
    est.T_now_init = *pose;
    int active = 0;
    for (const auto& r : rois_) active += r.state == RoiState::active ? 1 : 0;
    if (static_cast<float>(active) < p_.degraded_fraction * static_cast<float>(rois_.size())) {
      est.state = TrackState::degraded;
      est.reason = std::to_string(active) + " of " + std::to_string(rois_.size()) + " ROIs active";
    } else if (est.rms_m > p_.degraded_rms_m) {
      est.state = TrackState::degraded;
      est.reason = "inlier RMS " + std::to_string(est.rms_m * 1e3) + " mm";
    } else {
      est.state = TrackState::tracking;
    }
  }
  return finish();
}

}  // namespace ts::control
