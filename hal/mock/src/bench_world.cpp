#include "ts/hal/mock/bench_world.hpp"

#include <cmath>
#include <cstring>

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
  if (delivery_ns(next_) > now) {
    return Status::error("simulated endoscope: no new pair");
  }
  std::uint64_t k = next_;
  while (delivery_ns(k + 1) <= now) {
    ++k;
  }
  dropped_ += k - next_;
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
