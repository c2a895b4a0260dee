// The KeyDot marker tracker (paper Sec. III-B): the pose C_T_M of the probe's marker plate in the
// rectified left camera, at the camera's rate.
//
// OpenCV 4.6's findCirclesGrid cannot find an asymmetric grid of 3 rows (tracking_anchor.md
// section 5), so this is the project's own detector:
//   1. search window: the plate projected with the last pose plus a margin; the whole image when
//      there is no last pose or the window fails;
//   2. blobs: the dark side of an Otsu split of the window, opened 3 x 3 (a thin dark vessel
//      touching a circle must not join it to the outside), connected components filtered by area,
//      fill ratio, elongation and a bright ring around them (the plate's white); blobs of similar
//      area within a few diameters of each other form a group; a group of 21 is a plate candidate
//      (with up to 2 extra blobs, dark tissue spots beside the plate, every choice of 21 is tried
//      and the best-reprojecting pose kept; more extras are first dropped most isolated first);
//   3. sub-pixel centres: darkness-weighted centroids (weight = threshold - grey, clipped at 0) over
//      each blob and its 1-px rim;
//   4. labelling, projective only: the rows are the layout's only sets of 7 collinear centres; the
//      middle row has the other two on opposite sides; the direction of x is the ordering whose
//      homography to the layout fits (a 180-degree turn is not a symmetry of the layout), and z
//      towards the camera fixes which outer row is row 0;
//   5. pose: IPPE (planar PnP) refined by Levenberg-Marquardt; circles reprojecting worse than
//      max(0.5 px, 4 x the median) (a centre pulled by the dark shaft or edge next to it; at most 4)
//      are left out and the pose solved again; rejected when the RMS reprojection error exceeds
//      max_reprojection_px or the plate faces away;
//   6. partly hidden while tracking: with no group of 21 but one of min_partial_circles or more,
//      each centre takes the label of the nearest circle projected with the last pose (gated at a
//      third of the projected spacing, unique), and the pose is solved from the last one
//      (circles_used < 21). Never from a cold start: a partial plate is ambiguous without a prior.
// Every estimate carries the image's capture timestamp (the arm pose that goes with it must be
// taken from the servo loop's history at that time, control/pose_history.hpp). update() never
// throws for image content: a hidden, partly hidden or absent marker gives found = false with a
// reason.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "ts/core/image.hpp"
#include "ts/core/keydot.hpp"
#include "ts/core/pose.hpp"
#include "ts/kernels/geometry/cloud.hpp"
#include "ts/kernels/tracking/optical_flow.hpp"

namespace ts::control {

struct MarkerTrackerParams {
  KeyDot layout{};
  /// Pixels added around the projected plate for the windowed search (the plate moves at most a
  /// few mm between frames at 25 Hz: ~30 px at 65 mm).
  int search_margin_px = 40;
  /// Blobs smaller than this (px) are noise; larger than max_hole_area_px are not circles.
  int min_hole_area_px = 6;
  int max_hole_area_px = 4000;
  /// A blob's area over its bounding box area: a filled ellipse gives pi/4 = 0.785 with its axes
  /// along the image's, down to ~0.6 for a thin ellipse at 45 deg.
  double min_fill_ratio = 0.45;
  /// Circles of one plate have areas within this factor of their median (a tilt foreshortens all
  /// of them alike; only perspective across the plate makes them differ).
  double max_area_ratio = 2.5;
  /// Reject a pose whose RMS reprojection error exceeds this (pixels).
  double max_reprojection_px = 1.5;
  /// While tracking (a pose from the previous frame), a plate partly hidden (by the image border,
  /// the tissue, an instrument) is still estimated from this many circles or more, labelled by the
  /// previous pose's projection; 21 disables it.
  int min_partial_circles = 12;
};

struct MarkerEstimate {
  bool found = false;
  Pose C_T_M = Pose::Identity();     ///< valid when found
  double reprojection_rms_px = 0.0;  ///< over the circles used
  int circles_used = 0;              ///< 21, or fewer when outlying centres were left out
  std::int64_t capture_ns = 0;       ///< the image's capture time (Clock ns)
  bool windowed = false;             ///< found in the window around the last pose (not a full search)
  std::string reason;                ///< why not found
  double step_ms = 0.0;
  std::array<kernels::Point2f, KeyDot::kCircles> centres{};  ///< circle (i, j) at [i * 7 + j] when found
};

class MarkerTracker {
 public:
  /// camera: the rectified left camera (no distortion). Throws std::invalid_argument for a
  /// non-positive focal length or parameters outside their ranges.
  explicit MarkerTracker(const kernels::RectifiedCamera& camera, MarkerTrackerParams params = {});

  /// One frame (8-bit grey, 1 channel, the rectified left image).
  MarkerEstimate update(ImageView<const std::uint8_t> gray, std::int64_t capture_ns);
  /// Forgets the last pose: the next update searches the whole image.
  void reset() noexcept { have_last_ = false; }
  /// A predicted pose for the next update, taking the place of the last one (window search and the
  /// labelling of a partly hidden plate). For re-acquiring a marker that was lost while the probe
  /// moved: e.g. the last pose seen, moved on by the arm's motion since (kinematics). A partial
  /// plate is accepted only if its circles fall within a third of the spacing of the prediction's
  /// projections, so a poor prediction is refused rather than mislabelled.
  void predict(const Pose& C_T_M) noexcept {
    last_ = C_T_M;
    have_last_ = true;
  }

  [[nodiscard]] const MarkerTrackerParams& params() const noexcept { return p_; }

 private:
  struct PlateFit {
    bool ok = false;
    Pose C_T_M = Pose::Identity();
    double rms = 0.0;
    int used = 0;
    std::vector<cv::Point2d> img;  // labelled centres, circle (i, j) at i * 7 + j
    std::string reason;
  };
  bool detect(ImageView<const std::uint8_t> gray, int x0, int y0, int w, int h, MarkerEstimate& out);
  /// Labels 21 centres, solves and checks the pose.
  [[nodiscard]] PlateFit fit_plate(const std::vector<cv::Point2d>& centres) const;
  /// Tracking a partly hidden plate: labels each centre by the nearest circle projected with the
  /// last pose (within a third of the projected circle spacing, one centre per circle), solves from
  /// the last pose and checks as fit_plate does. Needs min_partial_circles on at least 2 rows.
  [[nodiscard]] PlateFit fit_partial(const std::vector<cv::Point2d>& centres) const;
  /// From a solved pose (rvec, tvec) of the correspondences: the robust pass, the RMS and the
  /// checks; fills f (ok, C_T_M, rms, used, reason). f.img is left as it is.
  bool solve_checked(std::vector<cv::Point3d> obj, std::vector<cv::Point2d> img, cv::Mat& rvec, cv::Mat& tvec,
                     int min_kept, PlateFit& f) const;

  kernels::RectifiedCamera cam_;
  MarkerTrackerParams p_;
  bool have_last_ = false;
  Pose last_ = Pose::Identity();
};

}  // namespace ts::control
