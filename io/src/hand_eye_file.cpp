#include "ts/io/hand_eye_file.hpp"

#include <cmath>
#include <opencv2/core.hpp>
#include <utility>

#include "file_storage.hpp"
#include "ts/io/errors.hpp"

namespace ts::io {

void write_hand_eye_file(const std::string& path, HandEyeFile f) {
  if (f.created.empty()) f.created = utc_now_iso8601();
  cv::FileStorage fs = open_storage(path, true, "hand-eye file");
  fs << "C_T_B" << pose_to_mat(f.C_T_B) << "E_T_M" << pose_to_mat(f.E_T_M) << "poses" << f.poses << "rms_rotation_deg"
     << f.rms_rotation_deg << "rms_translation_mm" << f.rms_translation_mm << "method" << f.method << "source"
     << f.source << "created" << f.created;
  cv::Mat offsets(1, 6, CV_64F);
  for (int i = 0; i < 6; ++i) offsets.at<double>(0, i) = f.joint_offsets[static_cast<std::size_t>(i)];
  fs << "joint_offsets" << offsets << "shaft_length_m" << f.shaft_length_m << "wrist_link_m" << f.wrist_link_m;
  fs.release();
}

HandEyeFile read_hand_eye_file(const std::string& path) {
  cv::FileStorage fs = open_storage(path, false, "hand-eye file");
  HandEyeFile f;
  f.C_T_B = read_storage_pose(fs, "hand-eye file", path, "C_T_B");
  f.E_T_M = read_storage_pose(fs, "hand-eye file", path, "E_T_M");
  fs["poses"] >> f.poses;
  fs["rms_rotation_deg"] >> f.rms_rotation_deg;
  fs["rms_translation_mm"] >> f.rms_translation_mm;
  fs["method"] >> f.method;
  fs["source"] >> f.source;
  fs["created"] >> f.created;
  if (!fs["joint_offsets"].empty()) {
    const cv::Mat m = read_storage_matrix(fs, "hand-eye file", path, "joint_offsets", 1, 6,
                                          "6 joint offsets (rad; the insertion's m)");
    for (int i = 0; i < 6; ++i) {
      const double v = m.at<double>(0, i);
      // Corrections are small: a large one is a unit mix-up (degrees, millimetres).
      if (!std::isfinite(v) || std::abs(v) > (i == 2 ? 0.01 : deg_to_rad(5.0))) {
        throw InputError("hand-eye file '" + path + "': field 'joint_offsets' entry " + std::to_string(i) + " = " +
                         std::to_string(v) +
                         " is not a plausible correction (radians, the insertion's metres; at most 5 deg / 10 mm)");
      }
      f.joint_offsets[static_cast<std::size_t>(i)] = v;
    }
  }
  fs["shaft_length_m"] >> f.shaft_length_m;
  fs["wrist_link_m"] >> f.wrist_link_m;
  for (const auto& [name, v] :
       {std::pair{"shaft_length_m", f.shaft_length_m}, std::pair{"wrist_link_m", f.wrist_link_m}}) {
    if (!std::isfinite(v) || std::abs(v) > 0.01) {
      throw InputError("hand-eye file '" + path + "': field '" + name + "' = " + std::to_string(v) +
                       " is not a plausible length correction (metres, at most 10 mm)");
    }
  }
  return f;
}

}  // namespace ts::io
