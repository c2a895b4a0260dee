// The bench world's ultrasound probe: a linear-array B-mode image sampled from a seeded volume of
// scatterers fixed in the tissue frame (paper Sec. IV-A; the stability measure of Sec. IV-C).
//
// Image formation (the convolution model of speckle): every voxel of a regular lattice in T holds
// a complex scatterer amplitude (independent Gaussian I and Q, seeded), scaled by the local
// echogenicity (background 1 varying +-25 % over millimetres, hyperechoic inclusion 2.2, vessel
// lumens 0.06 with bright walls 2.5). The image plane of the probe's contact frame P (x_P lateral,
// z_P depth, the array centred on the origin) samples the lattice trilinearly; the slice thickness
// is a binomial low-pass of the lattice across T's horizontal plane (the probe's elevation to
// within its 30 degree contact cone); the samples are convolved with the system's point
// spread function (separable Gaussian, axial sigma `axial_psf_m`, lateral `lateral_psf_m`), the
// envelope (|I + iQ|) takes depth attenuation and time-gain compensation, electronic noise
// (seeded per frame) is added and it is log-compressed over `dynamic_range_db` to 8 bits.
// Fully developed speckle results: the envelope is Rayleigh distributed and moves with the tissue.
//
// Contact (per array element = image column): the element is in contact when it is at most
// `max_gap_m` above the surface or pressed into it (measured along T's z, the phantom being a
// height field; deeper than `max_press_m` at the centre is reported as over-pressed) and the probe
// axis z_P is within `max_tilt_deg` of the inward normal at the array centre. Columns without contact are black;
// without any contact the frame is fully black (the paper's Fig. 6). Rows above the tissue surface (the gel gap) are
// black. Quality falls with tilt: the signal is scaled by cos^2 of the tilt over the 30 degree range, so noise rises
// relative to it.
//
// Geometry: columns at (c + 0.5 - width/2) lateral spacing along x_P, rows at (r + 0.5) axial
// spacing along z_P. Everything is a pure function of (seed, T_T_P, frame): identical inputs give
// identical images. The stability measure (NCC with a reference frame) is
// kernels::image_ncc.
#pragma once

#include <cstdint>
#include <functional>
#include <vector>

#include "ts/core/image.hpp"
#include "ts/core/pose.hpp"
#include "ts/hal/clock.hpp"
#include "ts/hal/mock/scene.hpp"
#include "ts/hal/ultrasound_source.hpp"

namespace ts::hal::mock {

struct UltrasoundParams {
  double width_m = 0.040;               ///< lateral extent of the array
  double depth_m = 0.040;               ///< imaging depth
  double lateral_spacing_m = 0.0002;    ///< per column (200 columns)
  double axial_spacing_m = 0.0001;      ///< per row (400 rows)
  double lattice_m = 0.0002;            ///< scatterer lattice spacing
  double axial_psf_m = 0.00012;         ///< PSF sigma along the beam
  double lateral_psf_m = 0.00020;       ///< PSF sigma across it
  double attenuation_db_per_m = 120.0;  ///< round trip, after time-gain compensation
  double noise_db = -42.0;              ///< electronic noise relative to the background echo
  double dynamic_range_db = 48.0;
  double max_gap_m = 0.0005;
  double max_press_m = 0.003;
  double max_tilt_deg = 30.0;
  double rate_hz = 25.0;
  double phantom_thickness_m = 0.030;  ///< the phantom's bottom at z_T = -thickness
};

/// A vessel: a cylinder of the phantom along direction d through point c (T frame); an inclusion: a
/// sphere.
struct Vessel {
  Vec3 c = Vec3::Zero();
  Vec3 d = Vec3::UnitY();
  double radius_m = 0.0;
};
struct Inclusion {
  Vec3 c = Vec3::Zero();
  double radius_m = 0.0;
};

struct UltrasoundContact {
  bool in_contact = false;    ///< any column in contact with the tilt in range
  double fraction = 0.0;      ///< columns in contact / columns
  double press_m = 0.0;       ///< at the array centre: + into the tissue, - gap above it
  double tilt_deg = 0.0;      ///< angle between z_P and the inward normal at the centre
  bool over_pressed = false;  ///< the centre pressed deeper than max_press_m
};

class UltrasoundSimulator {
 public:
  /// Builds the scatterer lattice over the phantom (seeded) and places two vessels and an inclusion
  /// under the dome. Throws std::invalid_argument on non-positive spacings or sizes.
  UltrasoundSimulator(const Phantom& phantom, std::uint64_t seed, UltrasoundParams params = {});

  /// Renders the frame of the probe at T_T_P (contact frame in the tissue frame) into `out`
  /// (resized to width_px x height_px, 1 channel). `frame` seeds the electronic noise.
  UltrasoundContact render(const Pose& T_T_P, std::uint64_t frame, Image<std::uint8_t>& out);
  /// Contact only, without the image.
  [[nodiscard]] UltrasoundContact contact(const Pose& T_T_P) const;

  [[nodiscard]] int width_px() const noexcept { return cols_; }
  [[nodiscard]] int height_px() const noexcept { return rows_; }
  [[nodiscard]] const UltrasoundParams& params() const noexcept { return p_; }
  [[nodiscard]] const std::vector<Vessel>& vessels() const noexcept { return vessels_; }
  [[nodiscard]] const Inclusion& inclusion() const noexcept { return inclusion_; }

 private:
  [[nodiscard]] double echogenicity(const Vec3& p) const noexcept;
  [[nodiscard]] UltrasoundContact contact_columns(const Pose& T_T_P, std::vector<std::uint8_t>& ok) const;

  const Phantom& phantom_;
  UltrasoundParams p_;
  std::uint64_t seed_;
  int cols_ = 0, rows_ = 0;
  int nx_ = 0, ny_ = 0, nz_ = 0;
  Vec3 origin_ = Vec3::Zero();        ///< lattice point (0, 0, 0) in T
  std::vector<std::int8_t> lattice_;  ///< interleaved I, Q per voxel, x fastest
  std::vector<Vessel> vessels_;
  Inclusion inclusion_;
  // Per-frame workspaces.
  std::vector<float> si_, sq_, ti_, tq_;
  std::vector<std::uint8_t> column_ok_;
  std::vector<float> axial_kernel_, lateral_kernel_;
};

/// hal::UltrasoundSource of the bench world: frames k exposed at k / rate_hz from activate() on
/// `clock`, each rendered by the simulator at the probe pose that `probe_in_tissue` gives for its
/// exposure time (T_T_P: the probe's contact frame in the tissue frame, the truth of the bench).
/// grab() returns the newest frame whose exposure has come (the grabber's latency is not
/// modelled) and counts the skipped ones as dropped; "no new frame" at once otherwise.
class SimUltrasoundSource final : public UltrasoundSource {
 public:
  SimUltrasoundSource(UltrasoundSimulator& sim, const Clock& clock,
                      std::function<Pose(std::int64_t t_ns)> probe_in_tissue);

  [[nodiscard]] Status configure() override;
  [[nodiscard]] Status activate() override;
  [[nodiscard]] Status deactivate() noexcept override;
  void finalize() noexcept override { life_.commit(LifecycleState::finalized); }
  [[nodiscard]] LifecycleState state() const noexcept override { return life_.state(); }
  [[nodiscard]] UltrasoundInfo info() const override;
  [[nodiscard]] Status grab(UltrasoundFrame& out, std::int64_t timeout_ns) noexcept override;

  [[nodiscard]] std::uint64_t dropped() const noexcept { return dropped_; }
  /// Ground truth of the last frame grab() delivered.
  [[nodiscard]] const UltrasoundContact& last_contact() const noexcept { return contact_; }

 private:
  [[nodiscard]] std::int64_t exposure_ns(std::uint64_t k) const noexcept;

  UltrasoundSimulator& sim_;
  const Clock& clock_;
  std::function<Pose(std::int64_t)> probe_in_tissue_;
  Lifecycle life_;
  std::int64_t start_ns_ = 0;
  std::uint64_t next_ = 0, dropped_ = 0;
  Image<std::uint8_t> frame_;
  UltrasoundContact contact_{};
};

}  // namespace ts::hal::mock
