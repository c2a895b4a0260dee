#include "ts/hal/mock/bench_world.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <stdexcept>

namespace ts::hal::mock {

BenchWorld::BenchWorld(BenchConfig config) : config_(std::move(config)), motion_(config_.motion) {
  phantom_ = std::make_unique<Phantom>(config_.phantom, load_texture(config_.texture));
  renderer_ = std::make_unique<StereoRenderer>(config_.rig, *phantom_, config_.probe, config_.render, config_.seed);
}

Pose BenchWorld::tissue_pose(double t_s) const { return config_.C_T_S * motion_.pose(t_s); }

Pose BenchWorld::marker_pose(double t_s) const { return probe_source_ ? probe_source_(t_s) : config_.C_T_M; }

SceneState BenchWorld::scene(double t_s) const {
  SceneState s;
  s.C_T_T = tissue_pose(t_s);
  s.C_T_M = marker_pose(t_s);
  return s;
}

std::string_view to_string(SceneFaultKind k) noexcept {
  return k == SceneFaultKind::instrument ? "instrument" : "marker_hidden";
}

void BenchWorld::schedule(const SceneFault& fault) {
  if (!(fault.duration_s > 0.0) || !std::isfinite(fault.start_s)) {
    throw std::invalid_argument("bench world: a scene fault needs a finite start and a duration > 0 s");
  }
  faults_.push_back(fault);
}

namespace {

/// An instrument seen end-on: a flat grey disc at depth z (m), centred at (u, v) in the left image,
/// painted where it is in front of what was rendered, in both views and their ground truth.
void paint_instrument(RenderedPair& p, const kernels::RectifiedCamera& cam, double u, double v, double radius_px,
                      double z) {
  const double disparity = static_cast<double>(cam.f_px) * static_cast<double>(cam.baseline_m) / z;
  const cv::Vec3b grey(118, 122, 126);
  const auto fz = static_cast<float>(z);
  const int r = static_cast<int>(std::ceil(radius_px));
  for (int view = 0; view < 2; ++view) {
    cv::Mat& img = view == 0 ? p.left : p.right;
    cv::Mat& depth = view == 0 ? p.depth_left_m : p.depth_right_m;
    cv::Mat& labels = view == 0 ? p.labels_left : p.labels_right;
    const double cu = view == 0 ? u : u - disparity;
    for (int y = std::max(0, static_cast<int>(v) - r); y <= std::min(img.rows - 1, static_cast<int>(v) + r); ++y) {
      for (int x = std::max(0, static_cast<int>(cu) - r); x <= std::min(img.cols - 1, static_cast<int>(cu) + r); ++x) {
        const double dx = x - cu, dy = y - v;
        if (dx * dx + dy * dy > radius_px * radius_px) {
          continue;
        }
        float& d = depth.at<float>(y, x);
        if (!(std::isnan(d) || d > fz)) {
          continue;
        }
        d = fz;
        img.at<cv::Vec3b>(y, x) = grey;
        labels.at<std::uint8_t>(y, x) = static_cast<std::uint8_t>(Label::instrument);
        if (view == 0) {
          p.disparity_left_px.at<float>(y, x) = static_cast<float>(disparity);
          p.normals_left.at<cv::Vec3f>(y, x) = cv::Vec3f(0.0f, 0.0f, -1.0f);
        }
      }
    }
  }
}

}  // namespace

void BenchWorld::render(double t_s, std::uint64_t frame, RenderedPair& out) {
  const SceneState state = scene(t_s);
  renderer_->render(state, frame, out);
  const kernels::RectifiedCamera& cam = config_.rig.camera;
  for (const SceneFault& f : faults_) {
    if (!f.active(t_s)) {
      continue;
    }
    if (f.kind == SceneFaultKind::instrument) {
      const double progress = (t_s - f.start_s) / f.duration_s;
      paint_instrument(out, cam, 100.0 + 520.0 * progress, 0.5 * config_.rig.height_px, 55.0, 0.040);
    } else if (state.probe_visible) {
      // A disc in front of the whole plate, covering its four corners' projections.
      const auto pl = config_.probe.marker.plate();
      double u = 0.0, v = 0.0, z_min = 1e9;
      std::array<Vec3, 4> corners{};
      for (int i = 0; i < 4; ++i) {
        corners[static_cast<std::size_t>(i)] = state.C_T_M * Vec3(pl[i & 1], pl[2 + (i >> 1)], 0.0);
      }
      std::array<double, 8> uv{};
      for (std::size_t i = 0; i < 4; ++i) {
        const Vec3& q = corners[i];
        z_min = std::min(z_min, q.z());
        uv[2 * i] = static_cast<double>(cam.f_px) * q.x() / q.z() + static_cast<double>(cam.cx);
        uv[2 * i + 1] = static_cast<double>(cam.f_px) * q.y() / q.z() + static_cast<double>(cam.cy);
        u += 0.25 * uv[2 * i];
        v += 0.25 * uv[2 * i + 1];
      }
      double radius = 0.0;
      for (std::size_t i = 0; i < 4; ++i) {
        radius = std::max(radius, std::hypot(uv[2 * i] - u, uv[2 * i + 1] - v));
      }
      if (z_min > 0.008) {
        paint_instrument(out, cam, u, v, radius + 3.0, z_min - 0.003);
      }
    }
  }
}

SimStereoCamera::SimStereoCamera(BenchWorld& world, const Clock& clock) : world_(world), clock_(clock) {}

Status SimStereoCamera::configure() {
  if (const Status s = lifecycle_.can_configure(); !s) {
    return s;
  }
  if (!(world_.config().camera_rate_hz > 0.0) || world_.config().camera_latency_ns < 0) {
    return Status::error("simulated endoscope: rate %.3f Hz and latency %lld ns must be positive",
                         world_.config().camera_rate_hz, static_cast<long long>(world_.config().camera_latency_ns));
  }
  lifecycle_.commit(LifecycleState::inactive);
  return Status::ok();
}

Status SimStereoCamera::activate() {
  if (const Status s = lifecycle_.can_activate(); !s) {
    return s;
  }
  start_ns_ = clock_.now_ns();
  next_ = 0;
  dropped_ = 0;
  lost_ = 0;
  lifecycle_.commit(LifecycleState::active);
  return Status::ok();
}

Status SimStereoCamera::deactivate() noexcept {
  if (const Status s = lifecycle_.can_deactivate(); !s) {
    return s;
  }
  lifecycle_.commit(LifecycleState::inactive);
  return Status::ok();
}

void SimStereoCamera::finalize() noexcept { lifecycle_.commit(LifecycleState::finalized); }

CameraInfo SimStereoCamera::info() const {
  const auto& c = world_.config();
  return {c.rig.width_px, c.rig.height_px, c.camera_rate_hz, true,
          "bench world seed " + std::to_string(c.seed) + ", " + world_.motion().describe()};
}

std::int64_t SimStereoCamera::delivery_ns(std::uint64_t k) const noexcept {
  const std::int64_t e = exposure_ns(k);
  std::int64_t d = e + world_.config().camera_latency_ns;
  for (const CameraFault& f : faults_) {
    if (f.kind == CameraFaultKind::frame_delay && f.covers(e)) {
      d += f.delay_ns;
    }
  }
  return d;
}

bool SimStereoCamera::is_lost(std::uint64_t k) const noexcept {
  const std::int64_t e = exposure_ns(k);
  return std::any_of(faults_.begin(), faults_.end(),
                     [&](const CameraFault& f) { return f.kind == CameraFaultKind::frame_drop && f.covers(e); });
}

std::int64_t SimStereoCamera::exposure_ns(std::uint64_t k) const noexcept {
  return start_ns_ +
         static_cast<std::int64_t>(std::llround(static_cast<double>(k) * 1e9 / world_.config().camera_rate_hz));
}

Status SimStereoCamera::grab(StereoFrame& out, std::int64_t /*timeout_ns*/) noexcept {
  if (const Status s = lifecycle_.can_read(); !s) {
    return s;
  }
  if (lifecycle_.state() != LifecycleState::active) {
    return Status::error("simulated endoscope: grab() needs the camera active");
  }
  const auto& rig = world_.config().rig;
  if (out.left.width() != rig.width_px || out.left.height() != rig.height_px || out.left.channels() != 3 ||
      out.right.width() != rig.width_px || out.right.height() != rig.height_px || out.right.channels() != 3) {
    return Status::error("simulated endoscope: frame buffers must be %dx%d BGR", rig.width_px, rig.height_px);
  }
  const std::int64_t now = clock_.now_ns();
  // The newest pair that has arrived; lost pairs never arrive, a delayed one may be overtaken.
  std::uint64_t k = next_;
  bool found = false;
  for (std::uint64_t j = next_; exposure_ns(j) <= now; ++j) {
    if (!is_lost(j) && delivery_ns(j) <= now) {
      k = j;
      found = true;
    }
  }
  if (!found) {
    return Status::error("simulated endoscope: no new pair");
  }
  std::uint64_t lost_before = 0;
  for (std::uint64_t j = next_; j < k; ++j) {
    lost_before += is_lost(j) ? 1 : 0;
  }
  lost_ += lost_before;
  dropped_ += k - next_ - lost_before;
  next_ = k + 1;
  const double t_s = static_cast<double>(exposure_ns(k) - start_ns_) * 1e-9;
  try {
    world_.render(t_s, k, pair_);
  } catch (const std::exception& e) {
    return Status::deactivate("simulated endoscope: rendering failed: %s", e.what());
  }
  for (int y = 0; y < rig.height_px; ++y) {
    std::memcpy(out.left.view().row(y), pair_.left.ptr<std::uint8_t>(y), static_cast<std::size_t>(rig.width_px) * 3);
    std::memcpy(out.right.view().row(y), pair_.right.ptr<std::uint8_t>(y), static_cast<std::size_t>(rig.width_px) * 3);
  }
  out.capture_ns = exposure_ns(k);
  out.sequence = k;
  out.rectified = true;
  return Status::ok();
}

}  // namespace ts::hal::mock
