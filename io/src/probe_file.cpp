#include "ts/io/probe_file.hpp"

#include <opencv2/core.hpp>

#include "file_storage.hpp"
#include "ts/io/errors.hpp"

namespace ts::io {

namespace {
constexpr const char* kKind = "probe file";
}  // namespace

void write_probe_file(const std::string& path, ProbeFile f) {
  if (f.created.empty()) f.created = utc_now_iso8601();
  cv::FileStorage fs = open_storage(path, true, kKind);
  fs << "name" << f.name << "M_T_P" << pose_to_mat(f.M_T_P) << "array_length_mm" << f.array_length_mm
     << "contact_source" << f.contact_source << "pivot_poses" << f.pivot_poses << "pivot_rms_mm" << f.pivot_rms_mm
     << "created" << f.created;
  fs.release();
}

ProbeFile read_probe_file(const std::string& path) {
  cv::FileStorage fs = open_storage(path, false, kKind);
  ProbeFile f;
  fs["name"] >> f.name;
  if (f.name.empty()) {
    throw InputError(std::string(kKind) + " '" + path + "': field 'name' is missing or empty (name the probe)");
  }
  f.M_T_P = read_storage_pose(fs, kKind, path, "M_T_P");
  if (f.M_T_P.translation().norm() > 0.3) {
    throw InputError(std::string(kKind) + " '" + path + "': field 'M_T_P' puts the contact point " +
                     std::to_string(f.M_T_P.translation().norm()) +
                     " m from the marker: the file's lengths are metres (millimetres given?)");
  }
  fs["array_length_mm"] >> f.array_length_mm;
  if (!fs["contact_source"].empty()) fs["contact_source"] >> f.contact_source;
  if (f.contact_source != "nominal" && f.contact_source != "pivot") {
    throw InputError(std::string(kKind) + " '" + path + "': field 'contact_source' is '" + f.contact_source +
                     "', expected nominal or pivot");
  }
  fs["pivot_poses"] >> f.pivot_poses;
  fs["pivot_rms_mm"] >> f.pivot_rms_mm;
  fs["created"] >> f.created;
  return f;
}

}  // namespace ts::io
