// The tissue tracking module (paper Sec. III-D, Fig. 3): the rigid motion of the tissue from the
// initial (reference) frame to the current one, robust to occlusion by the arm and the probe.
//
// Each frame (rectified left image, organised point cloud of the same size):
//   I.   HSV segmentation of the tissue pixels (kernels::hsv_mask);
//   II.  MedianFlow, previous frame -> current frame, on a sparse set of ROIs placed at init at the
//        most distinctive ORB features of the tissue, spread over the surface; each ROI carries the
//        3-D point at its centre (robust and sub-pixel: the median depth of the valid cloud points
//        in a small window, moved to the sub-pixel centre by the median depth slopes, on the
//        centre's viewing ray; the cloud's x, y must follow the camera model given);
//   III. an ROI is stopped when MedianFlow fails, when its tissue fraction drops under a threshold
//        (occlusion), or when its appearance (intensity histogram and ORB descriptor) departs from
//        its reference;
//   IV.  RANSAC over triples of (initial, current) ROI-centre 3-D points, Kabsch with the
//        reflection fix, refined on all inliers: the pose M = T_now_init;
//   V.   a stopped ROI is re-initialised by projecting its initial 3-D point with K M p; it is
//        accepted when its appearance matches the reference there again.
// The ROI states of each frame are reported: active (blue in Fig. 3), stopped (red),
// re-initialised this frame (green).
//
// Frames and units: points and poses in the rectified left camera frame C, metres; M maps a point
// of the tissue as it was at init (in C) to where it is now (in C). Pixels as in kernels (centre
// of pixel (i, j) at (i, j)). The class is pure: no threads, no I/O; update() never throws for
// frame content (empty or mismatched frames and NaN clouds give state lost / degraded with a
// reason) and never returns a non-finite pose.
#pragma once

#include <cstdint>
#include <opencv2/core.hpp>
#include <opencv2/features2d.hpp>
#include <optional>
#include <string>
#include <vector>

#include "ts/core/image.hpp"
#include "ts/core/pose.hpp"
#include "ts/kernels/geometry/cloud.hpp"
#include "ts/kernels/geometry/rigid.hpp"
#include "ts/kernels/stereo/disparity_refine.hpp"
#include "ts/kernels/tracking/appearance.hpp"
#include "ts/kernels/tracking/median_flow.hpp"

namespace ts::control {

struct TissueTrackerParams {
  /// Tissue colour (OpenCV 8-bit HSV): reds and pinks, hue 135..179 and 0..15 (wraps), S >= 40
  /// (drops specular highlights and the grey metal of the instruments), V >= 40 (drops shadow).
  /// On the shared in-vivo frame about 99 % of the hues lie in 135..15 (docs/tracking.md).
  kernels::HsvRange tissue{135, 15, 40, 255, 40, 255};
  int rois = 30;       ///< ROIs placed at init (the issue's 30-ROI tracking step)
  int roi_width = 20;  ///< ROI size in pixels (the paper's 20 x 25)
  int roi_height = 25;
  /// ROIs are at least this far apart (centre to centre, px) so that they spread over the surface
  /// and RANSAC's triples are well conditioned; 1.5 ROI widths.
  float min_spacing_px = 30.0f;
  /// ROIs stay this far from the image border: the ORB descriptor needs a 31 x 31 patch plus its
  /// smoothing margin around the centre, and MedianFlow's pyramid a few pixels more.
  int border_px = 40;
  /// Occlusion: stop an ROI when fewer than this fraction of its pixels are tissue. 0.6 tolerates
  /// an instrument edge in the corner of a box but not a box half covered.
  float min_tissue_fraction = 0.6f;
  /// Appearance, histogram: stop when the correlation (HISTCMP_CORREL) of the ROI's 32-bin grey
  /// histogram with its reference drops below this: halfway between 1 (the same appearance) and 0
  /// (unrelated histograms); the occlusion and blob tests in tests/control exercise it.
  float min_histogram_correlation = 0.5f;
  int histogram_bins = 32;
  /// Appearance, ORB: stop when the Hamming distance of the ROI-centre ORB descriptor (256 bits)
  /// to its reference exceeds this: well below the ~128 bits by which unrelated binary
  /// descriptors differ on average.
  int max_orb_distance = 80;
  /// 3-D point of an ROI: from the valid cloud depths in this window (odd, px) around the ROI
  /// centre, by medians (see the file comment), so a missing or noisy disparity does not move it.
  int cloud_window = 11;
  /// At least this many valid cloud points in the window, else the ROI has no 3-D point this frame.
  int min_cloud_points = 5;
  /// With the rectified grey pair given to init()/update(): each ROI-centre depth is refined by
  /// aligning the left and right images around the centre (kernels::stereo::refine_disparity),
  /// started from the cloud's; an ROI whose refinement is refused has no 3-D point that frame.
  /// The cloud's depth carries ELAS's sub-pixel bias towards whole pixels, which a rigid fit over
  /// 30 points turns into rotation error whenever the tissue moves in depth.
  bool refine_depth = true;
  /// The refinement may move the cloud's disparity by 0.5 px at most (the kernel allows 1.5):
  /// ELAS's sub-pixel error is a few tenths of a pixel, none of 6k refinements on the bench
  /// (in-hand, seed 1) moved more than 0.4 px, and one that settled 0.5-0.6 px off on a pair whose
  /// eyes are shaded differently cost the tracker 0.05 deg on average (test_tissue_tracker).
  kernels::stereo::DisparityRefineParams refine = [] {
    kernels::stereo::DisparityRefineParams r;
    r.max_change_px = 0.5f;
    return r;
  }();
  /// RANSAC over ROI correspondences, 0.75 mm inlier threshold. At 65 mm with f = 630 px and a
  /// 4.1 mm baseline 0.1 px of disparity is 0.16 mm of depth, so ELAS's sub-pixel error (a few
  /// tenths of a pixel) stays inside. The ROIs' residuals on the bench (30 s holds, free-form and
  /// profile 3 along z, seed 2: 13.5k) have a median of 0.05 mm, 99.9 % below 0.35-0.48 mm; an ROI
  /// beside an occluder's edge, its depth window fattened 1.4-1.5 mm towards the camera, stayed
  /// inside the kernel's 1.5 mm default and tilted the pose by up to 5.6 deg (in-hand, seed 1).
  kernels::RansacRigidParams ransac = [] {
    kernels::RansacRigidParams r;
    r.inlier_threshold_m = 0.75e-3;
    return r;
  }();
  /// An ROI that is a RANSAC outlier for this many consecutive frames is stopped (it drifted).
  int max_outlier_frames = 3;
  /// Fewer active ROIs with a 3-D point than this: no pose (state lost). 3 is RANSAC's minimum.
  int min_pose_rois = 3;
  /// Fewer active ROIs than this fraction of the placed ones, or an inlier RMS above
  /// degraded_rms_m, gives state degraded (the pose is still reported).
  float degraded_fraction = 0.5f;
  double degraded_rms_m = 1.0e-3;
  kernels::MedianFlowParams median_flow{};
};

enum class RoiState : std::uint8_t { active, stopped, reinitialised };
[[nodiscard]] const char* to_string(RoiState s) noexcept;

/// Why an ROI is stopped (none while active).
enum class StopReason : std::uint8_t { none, flow_failed, occluded, histogram, orb, outlier, left_image };
[[nodiscard]] const char* to_string(StopReason r) noexcept;

struct RoiReport {
  kernels::Box box{};  ///< current box (stopped: the last box it had)
  RoiState state = RoiState::active;
  StopReason reason = StopReason::none;
  Vec3 initial_point_C = Vec3::Zero();  ///< its 3-D point at init
  std::optional<Vec3> point_C;          ///< its 3-D point now (active ROIs with enough cloud points)
  bool inlier = false;                  ///< used by this frame's pose
  float tissue_fraction = 0.0f;
  float histogram_correlation = 0.0f;
  int orb_distance = 0;
};

enum class TrackState : std::uint8_t { uninitialised, tracking, degraded, lost };
[[nodiscard]] const char* to_string(TrackState s) noexcept;

struct TissueEstimate {
  TrackState state = TrackState::uninitialised;
  std::optional<Pose> T_now_init;  ///< M; present for tracking and degraded, always finite
  int active = 0, stopped = 0, reinitialised = 0, inliers = 0;
  double rms_m = 0.0;    ///< RANSAC inlier RMS
  std::string reason;    ///< why lost / degraded (empty while tracking)
  double step_ms = 0.0;  ///< wall time of this update (all five parts)
};

/// The rectified grey pair the cloud was computed from (optional; empty views: no refinement).
struct StereoGray {
  ImageView<const std::uint8_t> left, right;
};

class TissueTracker {
 public:
  /// camera: the rectified left camera (f, cx, cy; the cloud must be in its frame). Throws
  /// std::invalid_argument for parameters outside their documented ranges.
  explicit TissueTracker(const kernels::RectifiedCamera& camera, TissueTrackerParams params = {});

  /// Places the ROIs on the reference frame. bgr: 8-bit, 3 channels; cloud: float, 3 channels
  /// (x, y, z metres in C, NaN = no point), same size. Returns the estimate of the reference
  /// frame (identity pose) or state lost with a reason (too few distinctive tissue ROIs, bad frame).
  /// stereo: the grey pair for refine_depth (both the size of bgr), or empty.
  TissueEstimate init(ImageView<const std::uint8_t> bgr, ImageView<const float> cloud, StereoGray stereo = {});
  /// One frame. Before a successful init(): state uninitialised.
  TissueEstimate update(ImageView<const std::uint8_t> bgr, ImageView<const float> cloud, StereoGray stereo = {});

  [[nodiscard]] const std::vector<RoiReport>& rois() const noexcept { return rois_; }
  [[nodiscard]] const TissueTrackerParams& params() const noexcept { return p_; }
  /// The last tissue mask (255 = tissue), for display and tests.
  [[nodiscard]] ImageView<const std::uint8_t> mask() const noexcept { return mask_.cview(); }

 private:
  struct Reference {
    std::vector<float> histogram;
    cv::Mat descriptor;  // 1 x 32 bytes
  };
  static bool check_stereo(const StereoGray& stereo, ImageView<const std::uint8_t> bgr, std::string& why);
  bool check_frame(ImageView<const std::uint8_t> bgr, ImageView<const float> cloud, std::string& why) const;
  void prepare(ImageView<const std::uint8_t> bgr);
  std::optional<Vec3> centre_point(ImageView<const float> cloud, const StereoGray& stereo, float cx, float cy) const;
  /// Tissue fraction, histogram and ORB checks of ROI i at `box`; fills r's figures and returns
  /// the first failing check (none when all pass).
  StopReason appearance(std::size_t i, const kernels::Box& box, RoiReport& r);
  bool descriptor_at(float cx, float cy, cv::Mat& out);
  [[nodiscard]] bool box_inside(const kernels::Box& b) const;

  kernels::RectifiedCamera cam_;
  TissueTrackerParams p_;
  kernels::MedianFlow mf_;
  cv::Ptr<cv::ORB> orb_;
  kernels::Pyramid prev_, cur_;
  Image<std::uint8_t> gray_, mask_;
  std::vector<RoiReport> rois_;
  std::vector<Reference> refs_;
  std::vector<int> outlier_frames_;
  std::vector<kernels::Box> boxes_;
  std::vector<kernels::MedianFlowResult> flow_;
  std::vector<std::size_t> flow_index_;
  std::vector<Vec3> src_, dst_;
  std::vector<std::uint8_t> inlier_;
  std::vector<std::size_t> corr_index_;
  std::vector<float> hist_tmp_;
  Pose last_pose_ = Pose::Identity();
  bool initialised_ = false;
  int width_ = 0, height_ = 0;
};

}  // namespace ts::control
