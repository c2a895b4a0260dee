#include "ts/hal/mock/ultrasound_sim.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <complex>
#include <cstring>
#include <stdexcept>

namespace ts::hal::mock {
namespace {

std::uint64_t mix64(std::uint64_t z) noexcept {
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
  return z ^ (z >> 31);
}

/// Two approximately standard normal values from one 64-bit hash (Irwin-Hall over 4 bytes each:
/// mean 510, standard deviation 147.8).
void gauss_pair(std::uint64_t h, float& a, float& b) noexcept {
  int s0 = 0, s1 = 0;
  for (int k = 0; k < 4; ++k) {
    s0 += static_cast<int>((h >> (8 * k)) & 0xFF);
    s1 += static_cast<int>((h >> (8 * k + 32)) & 0xFF);
  }
  constexpr float kInvSd = 1.0f / 147.8f;
  a = static_cast<float>(s0 - 510) * kInvSd;
  b = static_cast<float>(s1 - 510) * kInvSd;
}

std::vector<float> gaussian_kernel(double sigma_px) {
  const int r = std::max(1, static_cast<int>(std::ceil(3.0 * sigma_px)));
  std::vector<float> k(static_cast<std::size_t>(2 * r + 1));
  double energy = 0.0;
  for (int i = -r; i <= r; ++i) {
    const double v = std::exp(-0.5 * (i * i) / (sigma_px * sigma_px));
    k[static_cast<std::size_t>(i + r)] = static_cast<float>(v);
    energy += v * v;
  }
  // Unit energy: uncorrelated input keeps its variance.
  const double s = 1.0 / std::sqrt(energy);
  for (float& v : k) v = static_cast<float>(static_cast<double>(v) * s);
  return k;
}

constexpr float kScatterScale = 40.0f;  ///< int8 units per standard deviation of the scatterers

/// Heterogeneous parenchyma: the echogenicity varies by 1 + sum a sin(k.p + phase) (three plane
/// waves of 5-12 mm wavelength, +-25 % at most), evaluated along a beam by phasor rotation.
struct Wave {
  std::array<double, 3> k;  ///< rad/m
  double a, phase;
};
constexpr int kWaves = 3;
constexpr std::array<Wave, kWaves> kParenchyma{
    {{{830.0, 210.0, 470.0}, 0.10, 0.3}, {{-260.0, 540.0, -420.0}, 0.08, 1.9}, {{150.0, -330.0, 1120.0}, 0.07, 4.1}}};

/// log2 to 4e-4 (the exponent plus a 4096-entry table over the mantissa's top bits); x > 0.
inline float fast_log2(float x) noexcept {
  static const std::array<float, 4096> table = [] {
    std::array<float, 4096> t{};
    for (std::size_t i = 0; i < t.size(); ++i)
      t[i] = static_cast<float>(std::log2(1.0 + (static_cast<double>(i) + 0.5) / 4096.0));
    return t;
  }();
  std::uint32_t bits;
  std::memcpy(&bits, &x, sizeof bits);
  const int e = static_cast<int>((bits >> 23) & 0xFF) - 127;
  return static_cast<float>(e) + table[(bits >> 11) & 0xFFF];
}

}  // namespace

UltrasoundSimulator::UltrasoundSimulator(const Phantom& phantom, std::uint64_t seed, UltrasoundParams params)
    : phantom_(phantom), p_(params), seed_(seed) {
  if (!(p_.width_m > 0 && p_.depth_m > 0 && p_.lateral_spacing_m > 0 && p_.axial_spacing_m > 0 && p_.lattice_m > 0 &&
        p_.axial_psf_m > 0 && p_.lateral_psf_m > 0 && p_.phantom_thickness_m > 0 && p_.max_tilt_deg > 0)) {
    throw std::invalid_argument("ultrasound: sizes, spacings, PSF widths and the tilt limit must be positive");
  }
  cols_ = static_cast<int>(std::lround(p_.width_m / p_.lateral_spacing_m));
  rows_ = static_cast<int>(std::lround(p_.depth_m / p_.axial_spacing_m));
  const PhantomShape& sh = phantom_.shape();
  const double margin = 0.002;
  origin_ = Vec3(-0.5 * sh.width_m - margin, -0.5 * sh.depth_m - margin, -p_.phantom_thickness_m);
  const double top = sh.dome_m + sh.ripple_m + margin;
  nx_ = static_cast<int>(std::ceil((sh.width_m + 2 * margin) / p_.lattice_m)) + 1;
  ny_ = static_cast<int>(std::ceil((sh.depth_m + 2 * margin) / p_.lattice_m)) + 1;
  nz_ = static_cast<int>(std::ceil((top + p_.phantom_thickness_m) / p_.lattice_m)) + 1;
  const std::size_t voxels =
      static_cast<std::size_t>(nx_) * static_cast<std::size_t>(ny_) * static_cast<std::size_t>(nz_);
  lattice_.resize(2 * voxels);
  const std::uint64_t base = mix64(seed ^ 0x5A17E5CA77E2ULL);
  for (std::size_t i = 0; i < voxels; ++i) {
    float a = 0.0f, b = 0.0f;
    gauss_pair(mix64(base + 0x9E3779B97F4A7C15ULL * (i + 1)), a, b);
    lattice_[2 * i] = static_cast<std::int8_t>(std::clamp(std::lround(a * kScatterScale), -127L, 127L));
    lattice_[2 * i + 1] = static_cast<std::int8_t>(std::clamp(std::lround(b * kScatterScale), -127L, 127L));
  }
  // The slice thickness: the scatterers are low-passed across the tissue's horizontal plane (binomial
  // 1-4-6-4-1 along x_T and y_T, variance kept), which is the probe's elevation (and lateral)
  // direction to within the 30 degree contact cone; the image-plane PSF does the rest.
  {
    const std::size_t sy = 2 * static_cast<std::size_t>(nx_), sz = sy * static_cast<std::size_t>(ny_);
    const double norm = 1.0 / std::sqrt(70.0);  // 16 / sqrt(70) on the kernel /16: its energy is 70 / 256
    std::vector<int> line(static_cast<std::size_t>(std::max(nx_, ny_)) + 4);
    for (int pass = 0; pass < 2; ++pass) {
      const int n = pass == 0 ? nx_ : ny_;
      const std::size_t step = pass == 0 ? 2 : sy;
      const int other = pass == 0 ? ny_ : nx_;
      const std::size_t other_step = pass == 0 ? sy : 2;
      for (int z = 0; z < nz_; ++z) {
        for (int o = 0; o < other; ++o) {
          for (int ch = 0; ch < 2; ++ch) {
            std::int8_t* row0 = lattice_.data() + static_cast<std::size_t>(z) * sz +
                                static_cast<std::size_t>(o) * other_step + static_cast<std::size_t>(ch);
            // Zero-padded copy of the line, then the 5 taps.
            line[0] = line[1] = line[static_cast<std::size_t>(n) + 2] = line[static_cast<std::size_t>(n) + 3] = 0;
            for (int i = 0; i < n; ++i)
              line[static_cast<std::size_t>(i) + 2] = row0[static_cast<std::size_t>(i) * step];
            for (int i = 0; i < n; ++i) {
              const std::size_t c = static_cast<std::size_t>(i) + 2;
              const int acc = line[c - 2] + 4 * line[c - 1] + 6 * line[c] + 4 * line[c + 1] + line[c + 2];
              row0[static_cast<std::size_t>(i) * step] =
                  static_cast<std::int8_t>(std::clamp(std::lround(static_cast<double>(acc) * norm), -127L, 127L));
            }
          }
        }
      }
    }
  }
  // Structures under the dome, seeded: a vessel running roughly along y, a thinner one roughly along
  // x deeper down, and a hyperechoic inclusion.
  std::uint64_t st = mix64(seed + 0xC0FFEEULL);
  auto uni = [&st]() {
    st = mix64(st + 0x9E3779B97F4A7C15ULL);
    return 2.0 * (static_cast<double>(st >> 11) * 0x1.0p-53) - 1.0;
  };
  vessels_.push_back({Vec3(-0.008 + 0.003 * uni(), 0.0, -0.004 + 0.0015 * uni()),
                      Vec3(0.25 * uni(), 1.0, 0.08 * uni()).normalized(), 0.0018 + 0.0004 * uni()});
  vessels_.push_back({Vec3(0.0, 0.008 + 0.003 * uni(), -0.010 + 0.002 * uni()),
                      Vec3(1.0, 0.25 * uni(), 0.08 * uni()).normalized(), 0.0012 + 0.0003 * uni()});
  inclusion_ = {Vec3(0.006 + 0.003 * uni(), -0.006 + 0.003 * uni(), -0.006 + 0.002 * uni()), 0.004 + 0.001 * uni()};
  axial_kernel_ = gaussian_kernel(p_.axial_psf_m / p_.axial_spacing_m);
  lateral_kernel_ = gaussian_kernel(p_.lateral_psf_m / p_.lateral_spacing_m);
}

double UltrasoundSimulator::echogenicity(const Vec3& p) const noexcept {
  constexpr double kWall = 0.0003;
  double e = 1.0;
  for (const Vessel& v : vessels_) {
    const Vec3 r = p - v.c;
    const double d = (r - r.dot(v.d) * v.d).norm();
    if (d < v.radius_m) return 0.06;
    if (d < v.radius_m + kWall) e = 2.5;
  }
  const double di = (p - inclusion_.c).norm();
  if (di < inclusion_.radius_m) {
    // Soft rim over the outer 0.5 mm.
    e = std::max(e, 1.0 + 1.2 * std::clamp((inclusion_.radius_m - di) / 0.0005, 0.0, 1.0));
  }
  return e;
}

UltrasoundContact UltrasoundSimulator::contact_columns(const Pose& T_T_P, std::vector<std::uint8_t>& ok) const {
  UltrasoundContact c;
  ok.assign(static_cast<std::size_t>(cols_), 0);
  const Mat3 R = T_T_P.linear();
  const Vec3 o = T_T_P.translation();
  const Vec3 ex = R.col(0), ez = R.col(2);
  const Vec3 n = phantom_.normal(o.x(), o.y());
  c.tilt_deg = rad_to_deg(std::acos(std::clamp(ez.dot(-n), -1.0, 1.0)));
  c.press_m = phantom_.height(o.x(), o.y()) - o.z();
  c.over_pressed = c.press_m > p_.max_press_m;
  if (c.tilt_deg >= p_.max_tilt_deg) return c;
  int in = 0;
  for (int k = 0; k < cols_; ++k) {
    const double xl = (k + 0.5) * p_.lateral_spacing_m - 0.5 * p_.width_m;
    const Vec3 e = o + xl * ex;
    if (!phantom_.contains(e.x(), e.y())) continue;
    const double press = phantom_.height(e.x(), e.y()) - e.z();
    if (press >= -p_.max_gap_m) {
      ok[static_cast<std::size_t>(k)] = 1;
      ++in;
    }
  }
  c.fraction = static_cast<double>(in) / static_cast<double>(cols_);
  c.in_contact = in > 0;
  return c;
}

UltrasoundContact UltrasoundSimulator::contact(const Pose& T_T_P) const {
  std::vector<std::uint8_t> ok;
  return contact_columns(T_T_P, ok);
}

UltrasoundContact UltrasoundSimulator::render(const Pose& T_T_P, std::uint64_t frame, Image<std::uint8_t>& out) {
  if (out.width() != cols_ || out.height() != rows_ || out.channels() != 1) out = Image<std::uint8_t>(cols_, rows_, 1);
  for (int r = 0; r < rows_; ++r) {
    std::uint8_t* row = out.row(r);
    for (int k = 0; k < cols_; ++k) row[k] = 0;
  }
  const UltrasoundContact c = contact_columns(T_T_P, column_ok_);
  if (!c.in_contact) return c;
  const std::size_t n = static_cast<std::size_t>(rows_) * static_cast<std::size_t>(cols_);
  si_.assign(n, 0.0f);
  sq_.assign(n, 0.0f);
  ti_.assign(n, 0.0f);
  tq_.assign(n, 0.0f);
  const Mat3 R = T_T_P.linear();
  const Vec3 o = T_T_P.translation();
  const Vec3 ex = R.col(0), ez = R.col(2);
  const double inv = 1.0 / p_.lattice_m;
  const std::size_t sx = 2, sy = 2 * static_cast<std::size_t>(nx_), sz = sy * static_cast<std::size_t>(ny_);
  const double thick = p_.phantom_thickness_m;
  // 1. Scatterers along each contact column, from where the beam enters the tissue.
  for (int k = 0; k < cols_; ++k) {
    if (column_ok_[static_cast<std::size_t>(k)] == 0) continue;
    const Vec3 e = o + ((k + 0.5) * p_.lateral_spacing_m - 0.5 * p_.width_m) * ex;
    // Entry depth: 0 when the element is in the tissue, else where the beam crosses the surface.
    double entry = 0.0;
    auto above = [&](double d) {
      const Vec3 q = e + d * ez;
      return q.z() > phantom_.height(q.x(), q.y());
    };
    if (above(0.0)) {
      double lo = 0.0, hi = 4.0 * p_.max_gap_m;
      if (above(hi)) continue;  // grazing: the beam leaves the tissue
      for (int it = 0; it < 14; ++it) {
        const double mid = 0.5 * (lo + hi);
        (above(mid) ? lo : hi) = mid;
      }
      entry = hi;
    }
    // Compression: an element pressed into the tissue does not cut through it; the soft phantom
    // is squeezed between the face and its fixed bottom (uniaxially along the beam, linear strain,
    // no lateral bulge). The material from the undeformed surface, `surf` above the face (< 0),
    // to the bottom, `bottom` below it, fills image depths 0..bottom: depth d images the material
    // at surf + d (bottom - surf) / bottom. The face images the surface it touches, and pressing
    // deeper moves the deep tissue in the image more than the shallow.
    double surf = 0.0, scale = 1.0;
    if (entry == 0.0 && ez.z() < -0.5) {
      double lo = -4.0 * p_.max_press_m, hi = 0.0;  // lo above the surface, hi in the tissue
      if (above(lo)) {
        for (int it = 0; it < 14; ++it) {
          const double mid = 0.5 * (lo + hi);
          (above(mid) ? lo : hi) = mid;
        }
        surf = lo;
      }
      const double bottom = (e.z() + thick) / -ez.z();
      if (bottom > 1e-3) scale = (bottom - surf) / bottom;
    }
    const double axial = p_.axial_spacing_m * scale;  // tissue along the beam per image row
    const int r0 = std::clamp(static_cast<int>(std::ceil(entry / p_.axial_spacing_m - 0.5)), 0, rows_);
    std::array<std::complex<double>, kWaves> phasor, step;
    for (int w = 0; w < kWaves; ++w) {
      const Wave& wv = kParenchyma[static_cast<std::size_t>(w)];
      const Vec3 wave_k(wv.k[0], wv.k[1], wv.k[2]);
      const Vec3 q0 = e + (surf + (r0 + 0.5) * axial) * ez;
      phasor[static_cast<std::size_t>(w)] = std::polar(1.0, wave_k.dot(q0) + wv.phase);
      step[static_cast<std::size_t>(w)] = std::polar(1.0, wave_k.dot(ez) * axial);
    }
    for (int r = r0; r < rows_; ++r) {
      double hetero = 1.0;
      for (std::size_t w = 0; w < kWaves; ++w) {
        hetero += kParenchyma[w].a * phasor[w].imag();
        phasor[w] *= step[w];
      }
      const Vec3 q = e + (surf + (r + 0.5) * axial) * ez;
      if (q.z() < -thick || !phantom_.contains(q.x(), q.y())) continue;
      const Vec3 g = (q - origin_) * inv;
      const double fx = std::floor(g.x()), fy = std::floor(g.y()), fz = std::floor(g.z());
      const int ix = static_cast<int>(fx), iy = static_cast<int>(fy), iz = static_cast<int>(fz);
      if (ix < 0 || iy < 0 || iz < 0 || ix >= nx_ - 1 || iy >= ny_ - 1 || iz >= nz_ - 1) continue;
      const float ax = static_cast<float>(g.x() - fx), ay = static_cast<float>(g.y() - fy),
                  az = static_cast<float>(g.z() - fz);
      const std::int8_t* v = lattice_.data() + static_cast<std::size_t>(ix) * sx + static_cast<std::size_t>(iy) * sy +
                             static_cast<std::size_t>(iz) * sz;
      float acc[2];
      for (int ch = 0; ch < 2; ++ch) {
        const auto at = [&](std::size_t off) { return static_cast<float>(v[off + static_cast<std::size_t>(ch)]); };
        const float c00 = at(0) + ax * (at(sx) - at(0));
        const float c10 = at(sy) + ax * (at(sy + sx) - at(sy));
        const float c01 = at(sz) + ax * (at(sz + sx) - at(sz));
        const float c11 = at(sz + sy) + ax * (at(sz + sy + sx) - at(sz + sy));
        const float c0 = c00 + ay * (c10 - c00), c1 = c01 + ay * (c11 - c01);
        acc[ch] = c0 + az * (c1 - c0);
      }
      const float echo = static_cast<float>(echogenicity(q) * hetero);
      const std::size_t idx =
          static_cast<std::size_t>(r) * static_cast<std::size_t>(cols_) + static_cast<std::size_t>(k);
      si_[idx] = acc[0] * echo;
      sq_[idx] = acc[1] * echo;
    }
  }
  // 2. The point spread function: axial (down the columns), then lateral (along the rows).
  const int ra = static_cast<int>(axial_kernel_.size() / 2), rl = static_cast<int>(lateral_kernel_.size() / 2);
  for (int r = 0; r < rows_; ++r) {
    float* oi = ti_.data() + static_cast<std::size_t>(r) * static_cast<std::size_t>(cols_);
    float* oq = tq_.data() + static_cast<std::size_t>(r) * static_cast<std::size_t>(cols_);
    for (int j = -ra; j <= ra; ++j) {
      const int rr = r + j;
      if (rr < 0 || rr >= rows_) continue;
      const float w = axial_kernel_[static_cast<std::size_t>(j + ra)];
      const float* ii = si_.data() + static_cast<std::size_t>(rr) * static_cast<std::size_t>(cols_);
      const float* iq = sq_.data() + static_cast<std::size_t>(rr) * static_cast<std::size_t>(cols_);
      for (int k = 0; k < cols_; ++k) {
        oi[k] += w * ii[k];
        oq[k] += w * iq[k];
      }
    }
  }
  // 3. Envelope, attenuation, tilt quality, noise, log compression.
  const double tilt_q = std::cos(0.5 * kPi * c.tilt_deg / p_.max_tilt_deg);
  const float quality = static_cast<float>(tilt_q * tilt_q);
  // The background's envelope RMS with unit-energy kernels over the trilinearly sampled lattice
  // (the samples are correlated, so it exceeds kScatterScale * sqrt(2)): measured on the slab, 1.1x.
  const float bg_rms = 1.1f * kScatterScale * 1.41421356f;
  const float noise_sd = bg_rms * static_cast<float>(std::pow(10.0, p_.noise_db / 20.0)) / 1.41421356f;
  const float top_db = 20.0f * std::log10(bg_rms) + 20.0f;  // the background 20 dB under full scale
  const float db_scale = static_cast<float>(255.0 / p_.dynamic_range_db);
  const std::uint64_t fseed = mix64(seed_ * 0x2545F4914F6CDD1DULL + frame + 1);
  for (int r = 0; r < rows_; ++r) {
    const float gain =
        quality * static_cast<float>(std::pow(10.0, -p_.attenuation_db_per_m * (r + 0.5) * p_.axial_spacing_m / 20.0));
    const std::size_t base = static_cast<std::size_t>(r) * static_cast<std::size_t>(cols_);
    std::uint8_t* row = out.row(r);
    for (int k = 0; k < cols_; ++k) {
      if (column_ok_[static_cast<std::size_t>(k)] == 0) continue;
      float vi = 0.0f, vq = 0.0f;
      for (int j = -rl; j <= rl; ++j) {
        const int kk = k + j;
        if (kk < 0 || kk >= cols_) continue;
        const float w = lateral_kernel_[static_cast<std::size_t>(j + rl)];
        vi += w * ti_[base + static_cast<std::size_t>(kk)];
        vq += w * tq_[base + static_cast<std::size_t>(kk)];
      }
      float ni = 0.0f, nq = 0.0f;
      gauss_pair(mix64(fseed + 0x9E3779B97F4A7C15ULL * (base + static_cast<std::size_t>(k) + 1)), ni, nq);
      vi = vi * gain + noise_sd * ni;
      vq = vq * gain + noise_sd * nq;
      // 20 log10(env / top) = 10 log10(2) log2(env^2) - 20 log10(top).
      const float db = 3.0103f * fast_log2(std::max(vi * vi + vq * vq, 1e-12f)) - top_db;
      const float grey = 255.0f + db * db_scale;
      row[k] = static_cast<std::uint8_t>(std::clamp(grey, 0.0f, 255.0f));
    }
  }
  return c;
}

SimUltrasoundSource::SimUltrasoundSource(UltrasoundSimulator& sim, const Clock& clock,
                                         std::function<Pose(std::int64_t t_ns)> probe_in_tissue)
    : sim_(sim), clock_(clock), probe_in_tissue_(std::move(probe_in_tissue)) {}

Status SimUltrasoundSource::configure() {
  if (const Status s = life_.can_configure(); !s) {
    return s;
  }
  if (!probe_in_tissue_ || !(sim_.params().rate_hz > 0.0)) {
    return Status::error("simulated ultrasound: needs the probe's pose source and a positive frame rate");
  }
  life_.commit(LifecycleState::inactive);
  return Status::ok();
}

Status SimUltrasoundSource::activate() {
  if (const Status s = life_.can_activate(); !s) {
    return s;
  }
  start_ns_ = clock_.now_ns();
  next_ = dropped_ = 0;
  life_.commit(LifecycleState::active);
  return Status::ok();
}

Status SimUltrasoundSource::deactivate() noexcept {
  if (const Status s = life_.can_deactivate(); !s) {
    return s;
  }
  life_.commit(LifecycleState::inactive);
  return Status::ok();
}

UltrasoundInfo SimUltrasoundSource::info() const {
  const UltrasoundParams& p = sim_.params();
  return {sim_.width_px(),   sim_.height_px(), p.lateral_spacing_m,
          p.axial_spacing_m, p.rate_hz,        "bench world ultrasound (linear array, volume-sampled)"};
}

std::int64_t SimUltrasoundSource::exposure_ns(std::uint64_t k) const noexcept {
  return start_ns_ + static_cast<std::int64_t>(std::llround(static_cast<double>(k) * 1e9 / sim_.params().rate_hz));
}

Status SimUltrasoundSource::grab(UltrasoundFrame& out, std::int64_t /*timeout_ns*/) noexcept {
  if (life_.state() != LifecycleState::active) {
    return Status::error("simulated ultrasound: grab() needs the source active");
  }
  if (out.image.width() != sim_.width_px() || out.image.height() != sim_.height_px() || out.image.channels() != 1) {
    return Status::error("simulated ultrasound: frame buffers must be %dx%d grey", sim_.width_px(), sim_.height_px());
  }
  const std::int64_t now = clock_.now_ns();
  if (exposure_ns(next_) > now) {
    return Status::error("simulated ultrasound: no new frame");
  }
  std::uint64_t k = next_;
  while (exposure_ns(k + 1) <= now) {
    ++k;
  }
  dropped_ += k - next_;
  next_ = k + 1;
  const std::int64_t t = exposure_ns(k);
  try {
    contact_ = sim_.render(probe_in_tissue_(t), k, frame_);
  } catch (const std::exception& e) {
    return Status::deactivate("simulated ultrasound: rendering failed: %s", e.what());
  }
  for (int y = 0; y < frame_.height(); ++y) {
    std::memcpy(out.image.view().row(y), frame_.cview().row(y), static_cast<std::size_t>(frame_.width()));
  }
  out.capture_ns = t;
  out.sequence = k;
  return Status::ok();
}

}  // namespace ts::hal::mock
