// The KeyDot marker on the ultrasound probe (paper Sec. III-B): an asymmetric grid of 3 rows of 7
// black circles on a white plate. One definition for the marker tracker (control) and the bench
// world that renders it (hal/mock).
//
// Frame M: origin at the centre of circle (row 0, column 0), x along a row, y across rows, z out of
// the plate (towards the camera when it faces it). Circle (i, j) is at ((2j + i % 2) s, i s, 0),
// s = 2.5 mm (../shared/research/tracking_anchor.md section 5). Rotating the layout by 180 degrees
// does not map it onto itself (row 1 is offset by +s), so a view of it has one labelling.
#pragma once

#include <array>

#include "ts/core/pose.hpp"

namespace ts {

struct KeyDot {
  static constexpr int kRows = 3, kCols = 7, kCircles = kRows * kCols;
  double spacing_m = 0.0025;  ///< s: half the same-row centre distance
  double radius_m = 0.0010;
  double margin_m = 0.0030;  ///< white border around the outer circles
  /// Circle centre (row i, column j) in M.
  [[nodiscard]] Vec3 circle(int i, int j) const { return {(2.0 * j + (i % 2)) * spacing_m, i * spacing_m, 0.0}; }
  /// The plate rectangle in M: [x0, x1] x [y0, y1].
  [[nodiscard]] std::array<double, 4> plate() const {
    return {-margin_m, (2.0 * (kCols - 1) + 1.0) * spacing_m + margin_m, -margin_m, (kRows - 1) * spacing_m + margin_m};
  }
};

}  // namespace ts
