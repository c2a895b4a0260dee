// The bench world: the phantom moving on its platform, the probe, and the stereo endoscope that
// sees them, on the virtual clock (paper Sec. IV-A).
//
// BenchWorld owns the scene (phantom, motion, renderer) and answers "what is where at time t";
// SimStereoCamera is its hal::StereoCamera: pairs exposed at k / rate seconds, each delivered
// `latency_ns` after its exposure, stamped with the exposure (capture) time. Everything runs on a
// hal::Clock (virtual in simulation); the same seed gives bit-identical frames on the same build.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <string>

#include "ts/core/rates.hpp"
#include "ts/hal/clock.hpp"
#include "ts/hal/mock/scene.hpp"
#include "ts/hal/mock/stereo_renderer.hpp"
#include "ts/hal/motion.hpp"
#include "ts/hal/stereo_camera.hpp"

namespace ts::hal::mock {

struct BenchConfig {
  MotionSpec motion;
  std::uint64_t seed = 1;
  std::string texture;  ///< phantom texture image; empty: the default in-vivo frame
  PhantomShape phantom;
  ProbeModel probe;
  RenderOptions render;
  EndoscopeRig rig;
  Pose C_T_S = default_camera_T_stage();
  Pose C_T_M = default_camera_T_marker();  ///< the probe's pose while no arm holds it
  double camera_rate_hz = rates::kCameraRate_hz;
  std::int64_t camera_latency_ns = rates::kCameraLatency_ns;
};

class BenchWorld {
 public:
  /// Throws io::InputError when the texture cannot be read.
  explicit BenchWorld(BenchConfig config);

  /// C_T_T at t seconds: C_T_S * motion.pose(t).
  [[nodiscard]] Pose tissue_pose(double t_s) const;
  /// C_T_M at t seconds: from the probe source when one is set (the simulated arm), else fixed.
  [[nodiscard]] Pose marker_pose(double t_s) const;
  [[nodiscard]] SceneState scene(double t_s) const;
  /// Where the probe is, as a function of time (set by the arm simulation).
  void set_probe_source(std::function<Pose(double t_s)> source) { probe_source_ = std::move(source); }

  void render(double t_s, std::uint64_t frame, RenderedPair& out) { renderer_->render(scene(t_s), frame, out); }
  [[nodiscard]] const BenchConfig& config() const noexcept { return config_; }
  [[nodiscard]] const Phantom& phantom() const noexcept { return *phantom_; }
  [[nodiscard]] const TissueMotion& motion() const noexcept { return motion_; }
  [[nodiscard]] StereoRenderer& renderer() noexcept { return *renderer_; }

 private:
  BenchConfig config_;
  TissueMotion motion_;
  std::unique_ptr<Phantom> phantom_;
  std::unique_ptr<StereoRenderer> renderer_;
  std::function<Pose(double)> probe_source_;
};

/// hal::StereoCamera of the bench world. grab() returns the newest pair whose delivery time
/// (exposure + latency) has come on `clock`; pairs that became deliverable since the last grab but
/// were not taken count as dropped (they are never rendered). With nothing new, grab() returns
/// error "no new pair" at once (on the virtual clock waiting is the simulation driver's job).
class SimStereoCamera final : public StereoCamera {
 public:
  SimStereoCamera(BenchWorld& world, const Clock& clock);

  [[nodiscard]] Status configure() override;
  [[nodiscard]] Status activate() override;
  [[nodiscard]] Status deactivate() noexcept override;
  void finalize() noexcept override;
  [[nodiscard]] LifecycleState state() const noexcept override { return lifecycle_.state(); }
  [[nodiscard]] CameraInfo info() const override;
  [[nodiscard]] Status grab(StereoFrame& out, std::int64_t timeout_ns) noexcept override;
  [[nodiscard]] std::uint64_t dropped() const noexcept override { return dropped_; }

  /// Ground truth of the last pair grab() delivered.
  [[nodiscard]] const RenderedPair& last_render() const noexcept { return pair_; }
  /// Exposure time (clock ns) of pair k, and the delivery time.
  [[nodiscard]] std::int64_t exposure_ns(std::uint64_t k) const noexcept;
  [[nodiscard]] std::int64_t delivery_ns(std::uint64_t k) const noexcept {
    return exposure_ns(k) + world_.config().camera_latency_ns;
  }

 private:
  BenchWorld& world_;
  const Clock& clock_;
  Lifecycle lifecycle_;
  std::int64_t start_ns_ = 0;
  std::uint64_t next_ = 0;  ///< first pair not yet delivered
  std::uint64_t dropped_ = 0;
  RenderedPair pair_;
};

}  // namespace ts::hal::mock
