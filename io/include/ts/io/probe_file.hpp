// The probe description file: where the imaging probe touches the tissue relative to the marker on
// it (P*_T_M* of the paper's eq. 4, stored as its inverse M_T_P), read by the scan (`--probe`) and
// written by `tissue-scan calibrate pivot`. OpenCV FileStorage YAML with
//   name                 the probe ("UTS-533 + KeyDot 7x3", ...)
//   M_T_P                4x4, the contact frame P in the marker frame M (metres): origin on the
//                        transducer face's centre, z out of the face into the tissue, x along the array
//   array_length_mm      the transducer's aperture along x (informational; 0 = not given)
//   contact_source       how M_T_P's origin was obtained: "nominal" (drawings) or "pivot"
//   pivot_poses, pivot_rms_mm   the pivot calibration's poses and residual (when contact_source is pivot)
//   created              ISO 8601 UTC
// On reading, M_T_P must be a rigid transform with its origin within 0.3 m of the marker (a larger one
// is a unit mix-up); the name must not be empty.
#pragma once

#include <string>

#include "ts/core/pose.hpp"

namespace ts::io {

struct ProbeFile {
  std::string name;
  Pose M_T_P = Pose::Identity();
  double array_length_mm = 0.0;
  std::string contact_source = "nominal";
  int pivot_poses = 0;
  double pivot_rms_mm = 0.0;
  std::string created;  ///< filled in by write_probe_file when empty
};

/// Throws InputError naming the file when it cannot be written.
void write_probe_file(const std::string& path, ProbeFile file);
/// Throws InputError naming the file and the field on any problem.
[[nodiscard]] ProbeFile read_probe_file(const std::string& path);

}  // namespace ts::io
