// Shared inputs of the tracking kernel tests: the in-vivo frame and known similarity warps of it
// (tests/data/tracking/surgt_labelling_invivo, see its README.md).
#pragma once

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <stdexcept>
#include <string>

#include "ts/core/image.hpp"

namespace ts::test {

inline cv::Mat invivo_bgr() {
  const std::string path = std::string(TS_TEST_DATA_DIR) + "/tracking/surgt_labelling_invivo/left_0000.png";
  cv::Mat m = cv::imread(path, cv::IMREAD_COLOR);
  if (m.empty()) throw std::runtime_error("cannot read " + path);
  return m;
}

inline cv::Mat invivo_gray() {
  cv::Mat g;
  cv::cvtColor(invivo_bgr(), g, cv::COLOR_BGR2GRAY);
  return g;
}

/// A similarity warp about the image centre: a point p of the source lies at M p in the result.
struct Warp {
  double angle_deg = 0.0, scale = 1.0, tx = 0.0, ty = 0.0;
  [[nodiscard]] cv::Matx23d matrix(const cv::Size& size) const {
    cv::Mat m = cv::getRotationMatrix2D(
        cv::Point2f(static_cast<float>(size.width) / 2.0f, static_cast<float>(size.height) / 2.0f), angle_deg, scale);
    m.at<double>(0, 2) += tx;
    m.at<double>(1, 2) += ty;
    return cv::Matx23d(m);
  }
  [[nodiscard]] cv::Mat apply(const cv::Mat& src) const {
    cv::Mat out;
    cv::warpAffine(src, out, cv::Mat(matrix(src.size())), src.size(), cv::INTER_LINEAR, cv::BORDER_REFLECT_101);
    return out;
  }
  [[nodiscard]] cv::Point2d map(const cv::Size& size, cv::Point2d p) const {
    const cv::Matx23d m = matrix(size);
    return {m(0, 0) * p.x + m(0, 1) * p.y + m(0, 2), m(1, 0) * p.x + m(1, 1) * p.y + m(1, 2)};
  }
};

template <typename T>
ImageView<const T> view_of(const cv::Mat& m) {
  return ImageView<const T>(reinterpret_cast<const T*>(m.data), m.cols, m.rows, static_cast<std::ptrdiff_t>(m.step),
                            m.channels());
}

}  // namespace ts::test
