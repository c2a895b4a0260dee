// Reading matrices from OpenCV FileStorage files with messages that name the file and the field
// (internal to io).
#pragma once

#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstring>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <opencv2/core.hpp>
#include <string>

#include "ts/core/errno_text.hpp"
#include "ts/core/pose.hpp"
#include "ts/io/errors.hpp"

namespace ts::io {

/// Throws InputError "cannot open <what> '<path>': <the system's reason>" unless `path` can be
/// opened for reading, or "cannot write <what> '<path>': ..." unless its folder exists and can be
/// written, so that the user gets the reason, and not OpenCV's own log line before it.
inline void check_storage_path(const std::string& path, bool write, const std::string& what) {
  if (!write) {
    std::ifstream f(path);
    const int err = errno;  // before any allocation of the message
    if (!f) throw InputError("cannot open " + what + " '" + path + "': " + ts::errno_text(err).c_str());
    return;
  }
  const std::filesystem::path parent = std::filesystem::path(path).parent_path();
  const std::string folder = parent.empty() ? std::string(".") : parent.string();
  if (::access(folder.c_str(), W_OK) != 0) {
    const int err = errno;
    throw InputError("cannot write " + what + " '" + path + "': folder '" + folder +
                     "': " + ts::errno_text(err).c_str());
  }
}

/// Opens `path` for reading or for writing YAML; throws InputError "<cannot_what> '<path>' (<hint>)"
/// when that fails (OpenCV may throw or just fail).
inline cv::FileStorage open_storage(const std::string& path, bool write, const std::string& what) {
  check_storage_path(path, write, what);
  cv::FileStorage fs;
  try {
    fs.open(path, write ? cv::FileStorage::WRITE | cv::FileStorage::FORMAT_YAML : cv::FileStorage::READ);
  } catch (const cv::Exception&) {
  }
  if (!fs.isOpened()) {
    throw InputError(
        (write ? "cannot write " : "cannot open ") + what + " '" + path +
        (write ? "' (check the folder exists and is writable)" : "' (missing, or not OpenCV FileStorage YAML)"));
  }
  return fs;
}

/// Field `name` of `fs` as a CV_64F matrix of rows x cols (0 = any), all finite. Throws
/// InputError "<kind> '<path>': field '<name>' ..." naming what was expected (`expect`).
inline cv::Mat read_storage_matrix(const cv::FileStorage& fs, const char* kind, const std::string& path,
                                   const char* name, int rows, int cols, const char* expect) {
  const std::string where = std::string(kind) + " '" + path + "': field '" + name + "' ";
  const cv::FileNode node = fs[name];
  if (node.empty()) throw InputError(where + "is missing (expected " + expect + ")");
  cv::Mat m;
  try {
    node >> m;
  } catch (const cv::Exception&) {
    throw InputError(where + "is not a matrix (" + expect + ")");
  }
  if (m.empty() || (rows > 0 && m.rows != rows) || (cols > 0 && m.cols != cols) || m.channels() != 1) {
    throw InputError(where + "is " + std::to_string(m.rows) + "x" + std::to_string(m.cols) + ", expected " + expect);
  }
  m.convertTo(m, CV_64F);
  if (!cv::checkRange(m)) throw InputError(where + "holds a non-finite value");
  return m;
}

/// The current time in UTC, ISO 8601 ("2026-12-18T02:14:52Z"), for the files' "created" field.
inline std::string utc_now_iso8601() {
  const std::time_t now = std::time(nullptr);
  char b[32];
  std::tm tm{};
  gmtime_r(&now, &tm);
  std::strftime(b, sizeof b, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return b;
}

/// A pose as the 4x4 homogeneous matrix the files store.
inline cv::Mat pose_to_mat(const Pose& T) {
  cv::Mat m(4, 4, CV_64F);
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) m.at<double>(r, c) = T.matrix()(r, c);
  return m;
}

/// Field `name` as a rigid transform: 4x4, the rotation block orthonormal with det +1 (to 1e-6), the
/// last row 0 0 0 1. Throws InputError "<kind> '<path>': field '<name>' ..." otherwise.
inline Pose read_storage_pose(const cv::FileStorage& fs, const char* kind, const std::string& path, const char* name) {
  const cv::Mat m = read_storage_matrix(fs, kind, path, name, 4, 4, "a 4x4 homogeneous transform");
  Mat3 R;
  Vec3 t;
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) R(r, c) = m.at<double>(r, c);
    t(r) = m.at<double>(r, 3);
  }
  const bool last_row =
      m.at<double>(3, 0) == 0.0 && m.at<double>(3, 1) == 0.0 && m.at<double>(3, 2) == 0.0 && m.at<double>(3, 3) == 1.0;
  if (!last_row || (R.transpose() * R - Mat3::Identity()).norm() > 1e-6 || std::abs(R.determinant() - 1.0) > 1e-6) {
    throw InputError(
        std::string(kind) + " '" + path + "': field '" + name +
        "' is not a rigid transform (rotation block not orthonormal with det +1, or last row not 0 0 0 1)");
  }
  return make_pose(R, t);
}

}  // namespace ts::io
