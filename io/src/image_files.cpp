#include "ts/io/image_files.hpp"

#include <cerrno>
#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>
#include <stdexcept>
#include <vector>

#include "ts/core/errno_text.hpp"
#include "ts/io/errors.hpp"

namespace ts::io {
namespace {

cv::Mat load(const std::string& path, int flags) {
  std::ifstream probe(path, std::ios::binary);
  if (!probe) {
    throw InputError("cannot open image '" + path + "': " + ts::errno_text(errno).c_str());
  }
  cv::Mat m;
  try {
    m = cv::imread(path, flags);
  } catch (const cv::Exception& e) {
    throw InputError("cannot decode image '" + path + "': " + e.what());
  }
  if (m.empty()) {
    throw InputError("cannot decode image '" + path + "' (not an image format OpenCV reads, or truncated)");
  }
  if (m.depth() != CV_8U) {
    m.convertTo(m, CV_8U);
  }
  return m;
}

}  // namespace

cv::Mat load_gray(const std::string& path) { return load(path, cv::IMREAD_GRAYSCALE); }
cv::Mat load_bgr(const std::string& path) { return load(path, cv::IMREAD_COLOR); }

ImageView<const std::uint8_t> view_of(const cv::Mat& image) {
  return {image.ptr<std::uint8_t>(0), image.cols, image.rows, static_cast<std::ptrdiff_t>(image.step),
          image.channels()};
}

cv::Mat mat_of(Image<std::uint8_t>& image) {
  return {image.height(), image.width(), CV_8UC(image.channels()), image.data(),
          static_cast<std::size_t>(image.view().stride_bytes())};
}

ImageView<const float> float_view_of(const cv::Mat& map) {
  if (map.type() != CV_32FC1) {
    throw std::invalid_argument("float_view_of: the map must be CV_32FC1");
  }
  return {map.ptr<float>(), map.cols, map.rows, static_cast<std::ptrdiff_t>(map.step)};
}

void write_image(const std::string& path, const cv::Mat& image) {
  bool ok = false;
  try {
    ok = cv::imwrite(path, image);
  } catch (const cv::Exception& e) {
    throw InputError("cannot write image '" + path + "': " + e.what());
  }
  if (!ok) {
    throw InputError("cannot write image '" + path + "' (does the directory exist and is it writable?)");
  }
}

void write_pfm(const std::string& path, ImageView<const float> map) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  if (!out) {
    throw InputError("cannot write '" + path + "': " + ts::errno_text(errno).c_str());
  }
  out << "Pf\n" << map.width() << ' ' << map.height() << "\n-1.0\n";
  std::vector<float> row(static_cast<std::size_t>(map.width()));
  for (int y = map.height() - 1; y >= 0; --y) {
    const float* src = map.row(y);
    for (int x = 0; x < map.width(); ++x) {
      row[static_cast<std::size_t>(x)] = src[x] >= 0.0f ? src[x] : std::numeric_limits<float>::infinity();
    }
    static_assert(std::numeric_limits<float>::is_iec559);
    out.write(reinterpret_cast<const char*>(row.data()), static_cast<std::streamsize>(row.size() * sizeof(float)));
  }
  out.flush();
  if (!out) {
    throw InputError("cannot write '" + path + "': " + ts::errno_text(errno).c_str() + " (disk full?)");
  }
}

Image<float> read_pfm(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    throw InputError("cannot open '" + path + "': " + ts::errno_text(errno).c_str());
  }
  std::string magic;
  int w = 0, h = 0;
  double scale = 0;
  in >> magic >> w >> h >> scale;
  in.get();  // the single whitespace after the scale
  if (!in || magic != "Pf" || w <= 0 || h <= 0 || w > 1 << 15 || h > 1 << 15 || scale == 0) {
    throw InputError("'" + path + "' is not a grey PFM (expected 'Pf', a size and a non-zero scale)");
  }
  if (scale > 0) {
    throw InputError("'" + path + "' is a big-endian PFM; only little-endian (negative scale) is supported");
  }
  Image<float> map(w, h);
  for (int y = h - 1; y >= 0; --y) {
    in.read(reinterpret_cast<char*>(map.row(y)), static_cast<std::streamsize>(w) * 4);
  }
  if (!in) {
    throw InputError("'" + path + "' is truncated (expected " + std::to_string(w * h) + " floats)");
  }
  return map;
}

void write_ply(const std::string& path, const CloudPoint* points, std::size_t count) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  if (!out) {
    throw InputError("cannot write '" + path + "': " + ts::errno_text(errno).c_str());
  }
  out << "ply\nformat binary_little_endian 1.0\ncomment tissue-scan point cloud, metres, left camera frame\n"
      << "element vertex " << count << "\n"
      << "property float x\nproperty float y\nproperty float z\n"
      << "property float nx\nproperty float ny\nproperty float nz\n"
      << "property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n";
  for (std::size_t i = 0; i < count; ++i) {
    const CloudPoint& p = points[i];
    const float f[6] = {p.x, p.y, p.z, p.nx, p.ny, p.nz};
    out.write(reinterpret_cast<const char*>(f), sizeof f);
    const std::uint8_t c[3] = {p.r, p.g, p.b};
    out.write(reinterpret_cast<const char*>(c), sizeof c);
  }
  out.flush();
  if (!out) {
    throw InputError("cannot write '" + path + "': " + ts::errno_text(errno).c_str() + " (disk full?)");
  }
}

}  // namespace ts::io
