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
#include <string_view>
#include <vector>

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

/// Bench faults of the scene, scheduled on the world's time axis (seconds). Each is drawn into
/// both views at its disparity, with its exact depth, normal and label (Label::instrument) in the
/// ground truth. The instrument is flat grey (no sensor noise or blur of its own).
enum class SceneFaultKind : std::uint8_t {
  instrument,     ///< an instrument tip (a disc of 55 px radius, 40 mm from the camera) crosses the
                  ///< image left to right at mid-height over the fault's duration (over the tissue)
  marker_hidden,  ///< an instrument covers the probe's marker plate (a disc over the plate's four
                  ///< corners, 3 mm in front of its nearest one)
};
[[nodiscard]] std::string_view to_string(SceneFaultKind k) noexcept;

struct SceneFault {
  SceneFaultKind kind = SceneFaultKind::instrument;
  double start_s = 0.0;
  double duration_s = 1.0;  ///< > 0
  [[nodiscard]] bool active(double t_s) const noexcept { return t_s >= start_s && t_s < start_s + duration_s; }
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

  /// Renders the scene at t_s, then the scene faults active at t_s.
  void render(double t_s, std::uint64_t frame, RenderedPair& out);
  /// Adds a scene fault (throws std::invalid_argument for a duration <= 0).
  void schedule(const SceneFault& fault);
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
  std::vector<SceneFault> faults_;
};

/// Bench faults of the endoscope's stream, scheduled on the camera's clock by exposure time.
enum class CameraFaultKind : std::uint8_t {
  frame_drop,   ///< pairs exposed in the window never arrive (a gap in StereoFrame::sequence)
  frame_delay,  ///< pairs exposed in the window arrive `delay_ns` later than the usual latency
};
struct CameraFault {
  CameraFaultKind kind = CameraFaultKind::frame_drop;
  std::int64_t start_ns = 0;
  std::int64_t duration_ns = 0;  ///< 0: until the end
  std::int64_t delay_ns = 0;     ///< frame_delay only
  [[nodiscard]] bool covers(std::int64_t t_ns) const noexcept {
    return t_ns >= start_ns && (duration_ns <= 0 || t_ns < start_ns + duration_ns);
  }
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
  /// Pairs lost by the camera (frame_drop faults), apart from the consumer's drops.
  [[nodiscard]] std::uint64_t lost() const noexcept { return lost_; }
  /// Adds a stream fault (times on this camera's clock).
  void schedule(const CameraFault& fault) { faults_.push_back(fault); }

  /// Ground truth of the last pair grab() delivered.
  [[nodiscard]] const RenderedPair& last_render() const noexcept { return pair_; }
  /// Exposure time (clock ns) of pair k, and the delivery time.
  [[nodiscard]] std::int64_t exposure_ns(std::uint64_t k) const noexcept;
  [[nodiscard]] std::int64_t delivery_ns(std::uint64_t k) const noexcept;
  /// Whether pair k is lost by a frame_drop fault.
  [[nodiscard]] bool is_lost(std::uint64_t k) const noexcept;

 private:
  BenchWorld& world_;
  const Clock& clock_;
  Lifecycle lifecycle_;
  std::int64_t start_ns_ = 0;
  std::uint64_t next_ = 0;  ///< first pair not yet delivered
  std::uint64_t dropped_ = 0;
  std::uint64_t lost_ = 0;
  std::vector<CameraFault> faults_;
  RenderedPair pair_;
};

}  // namespace ts::hal::mock
