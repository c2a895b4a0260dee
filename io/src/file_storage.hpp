// Reading matrices from OpenCV FileStorage files with messages that name the file and the field
// (internal to io).
#pragma once

#include <opencv2/core.hpp>
#include <string>

#include "ts/io/errors.hpp"

namespace ts::io {

/// Opens `path` for reading or for writing YAML; throws InputError "<cannot_what> '<path>' (<hint>)"
/// when that fails (OpenCV may throw or just fail).
inline cv::FileStorage open_storage(const std::string& path, bool write, const std::string& what) {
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

}  // namespace ts::io
