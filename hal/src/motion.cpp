#include "ts/hal/motion.hpp"

#include <array>
#include <cmath>
#include <random>
#include <sstream>

#include "ts/io/errors.hpp"

namespace ts::hal {
namespace {

constexpr double kTwoPi = 2.0 * kPi;

struct Profile {
  double amplitude_m;
  double period_s;
};
Profile profile_of(MotionKind k) {
  switch (k) {
    case MotionKind::profile1:
      return {mm_to_m(1.5), 3.0};
    case MotionKind::profile2:
      return {mm_to_m(1.5), 5.0};
    case MotionKind::profile3:
      return {mm_to_m(2.5), 5.0};
    default:
      return {0.0, 1.0};
  }
}

}  // namespace

namespace {
struct KindName {
  MotionKind kind;
  const char* name;
};
constexpr std::array<KindName, 6> kKinds{{{MotionKind::still, "static"},
                                          {MotionKind::profile1, "profile1"},
                                          {MotionKind::profile2, "profile2"},
                                          {MotionKind::profile3, "profile3"},
                                          {MotionKind::free_form, "free-form"},
                                          {MotionKind::in_hand, "in-hand"}}};
}  // namespace

MotionKind parse_motion_kind(const std::string& t) {
  for (const auto& k : kKinds) {
    if (t == k.name) {
      return k.kind;
    }
  }
  throw io::InputError("unknown motion '" + t + "' (use static, profile1, profile2, profile3, free-form or in-hand)");
}

std::string to_string(MotionKind k) {
  for (const auto& e : kKinds) {
    if (e.kind == k) {
      return e.name;
    }
  }
  return "unknown";
}

Axis parse_axis(const std::string& t) {
  if (t.size() == 1 && t[0] >= 'x' && t[0] <= 'z') {
    return static_cast<Axis>(t[0] - 'x');
  }
  if (t == "xyz") {
    return Axis::xyz;
  }
  throw io::InputError("unknown axis '" + t + "' (use x, y, z or xyz)");
}

TissueMotion::TissueMotion(const MotionSpec& spec) : spec_(spec) {
  for (auto& c : translation_) {
    c.fill({0.0, 0.0, 0.0});
  }
  for (auto& c : rotation_) {
    c.fill({0.0, 0.0, 0.0});
  }
  const auto axis = static_cast<std::size_t>(spec.axis == Axis::xyz ? Axis::x : spec.axis);
  switch (spec.kind) {
    case MotionKind::still:
      return;
    case MotionKind::profile1:
    case MotionKind::profile2:
    case MotionKind::profile3: {
      const Profile p = profile_of(spec.kind);
      if (spec.axis != Axis::xyz) {
        translation_[axis][0] = {p.amplitude_m, kTwoPi / p.period_s, 0.0};  // sin(0) = 0: a pure sine
        return;
      }
      // All three axes: a seeded unit direction shares the amplitude, each axis its own phase.
      std::mt19937_64 rng(spec.seed);
      std::normal_distribution<double> gauss(0.0, 1.0);
      std::uniform_real_distribution<double> phase(0.0, kTwoPi);
      Vec3 u(gauss(rng), gauss(rng), gauss(rng));
      u.normalize();
      for (std::size_t i = 0; i < 3; ++i) {
        translation_[i][0] = {p.amplitude_m * std::abs(u[static_cast<Eigen::Index>(i)]), kTwoPi / p.period_s,
                              phase(rng)};
      }
      return;
    }
    case MotionKind::free_form:
    case MotionKind::in_hand:
      break;
  }
  // Seeded random sinusoids. value(t) = sum a (sin(w t + p) - sin p) stays within
  // [-2 sum|a|, 2 sum|a|] and has a peak-to-peak of at most 2 sum|a| and a rate of at most
  // sum |a| w, so scaling the amplitudes bounds both by construction.
  std::mt19937_64 rng(spec.seed);
  std::uniform_real_distribution<double> freq(0.05, 0.4), phase(0.0, kTwoPi), weight(0.2, 1.0);
  auto draw = [&](Channel& c, double max_p2p, double max_rate) {
    double sum_a = 0.0, sum_aw = 0.0;
    for (auto& w : c) {
      w = {weight(rng), kTwoPi * freq(rng), phase(rng)};
      sum_a += w.amplitude;
      sum_aw += w.amplitude * w.omega;
    }
    const double scale = std::min(max_p2p / (2.0 * sum_a), max_rate / sum_aw);
    for (auto& w : c) {
      w.amplitude *= scale;
    }
  };
  const bool free = spec.kind == MotionKind::free_form;
  // Speed bound on the vector: each axis at most 6 / sqrt(3) mm/s. Rotation angle bound on the
  // rotation vector: each component at most (limit / sqrt(3)) in absolute value (= 2 sum|a|).
  const double rot_limit = deg_to_rad(free ? 5.0 : 10.0) / std::sqrt(3.0);
  for (int i = 0; i < 3 && free; ++i) {
    draw(translation_[static_cast<std::size_t>(i)], mm_to_m(5.0), mm_to_m(6.0) / std::sqrt(3.0));
  }
  for (int i = 0; i < 3; ++i) {
    draw(rotation_[static_cast<std::size_t>(i)], rot_limit, deg_to_rad(free ? 4.0 : 8.0));
  }
}

double TissueMotion::value(const Channel& c, double t) {
  double v = 0.0;
  for (const auto& w : c) {
    v += w.amplitude * (std::sin(w.omega * t + w.phase) - std::sin(w.phase));
  }
  return v;
}

double TissueMotion::rate(const Channel& c, double t) {
  double v = 0.0;
  for (const auto& w : c) {
    v += w.amplitude * w.omega * std::cos(w.omega * t + w.phase);
  }
  return v;
}

Pose TissueMotion::pose(double t) const {
  const Vec3 p(value(translation_[0], t), value(translation_[1], t), value(translation_[2], t));
  const Vec3 r(value(rotation_[0], t), value(rotation_[1], t), value(rotation_[2], t));
  return make_pose(r, r.norm(), p);
}

Vec3 TissueMotion::velocity(double t) const {
  return {rate(translation_[0], t), rate(translation_[1], t), rate(translation_[2], t)};
}

std::string TissueMotion::describe() const {
  std::ostringstream s;
  const char* axes = "xyz";
  switch (spec_.kind) {
    case MotionKind::profile1:
    case MotionKind::profile2:
    case MotionKind::profile3: {
      const Profile p = profile_of(spec_.kind);
      if (spec_.axis == Axis::xyz) {
        s << to_string(spec_.kind) << " along x, y and z (seed " << spec_.seed << "): " << m_to_mm(p.amplitude_m)
          << " sin(2 pi t / " << p.period_s << " s + phase) mm shared among the axes";
      } else {
        s << to_string(spec_.kind) << " along " << axes[static_cast<int>(spec_.axis)] << ": " << m_to_mm(p.amplitude_m)
          << " sin(2 pi t / " << p.period_s << " s) mm";
      }
      break;
    }
    case MotionKind::free_form:
      s << "free-form (seed " << spec_.seed << "): <= 5 mm peak to peak per axis, <= 6 mm/s, <= 5 deg";
      break;
    case MotionKind::in_hand:
      s << "in-hand rotation (seed " << spec_.seed << "): <= 10 deg";
      break;
    case MotionKind::still:
      s << "static";
      break;
  }
  return s.str();
}

}  // namespace ts::hal
