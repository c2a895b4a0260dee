#include "ts/io/report.hpp"

#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>

#include "ts/io/errors.hpp"
#include "ts/io/image_files.hpp"

namespace ts::io {
namespace {

std::string html(const std::string& s) {
  std::string out;
  for (const char c : s) {
    switch (c) {
      case '&':
        out += "&amp;";
        break;
      case '<':
        out += "&lt;";
        break;
      case '>':
        out += "&gt;";
        break;
      case '"':
        out += "&quot;";
        break;
      default:
        out += c;
    }
  }
  return out;
}

std::string tick_label(double v, double step) {
  char buf[32];
  const int decimals = step >= 1.0 ? 0 : static_cast<int>(std::ceil(-std::log10(step) - 1e-9));
  std::snprintf(buf, sizeof buf, "%.*f", std::clamp(decimals, 0, 6), std::abs(v) < 1e-12 * step ? 0.0 : v);
  return buf;
}

}  // namespace

std::vector<double> nice_ticks(double lo, double hi, int count) {
  if (!(hi > lo) || !std::isfinite(lo) || !std::isfinite(hi)) {
    return {lo};
  }
  const double raw = (hi - lo) / std::max(1, count);
  const double mag = std::pow(10.0, std::floor(std::log10(raw)));
  const double norm = raw / mag;
  const double step = (norm < 1.5 ? 1.0 : norm < 3.0 ? 2.0 : norm < 7.0 ? 5.0 : 10.0) * mag;
  // Tick k is (first + k) step, counted rather than accumulated: an accumulated v += step never
  // moves when step is below v's resolution (a range of 1e5 at an offset of 1e20) and the loop
  // would not end. The count is bounded for the same reason.
  const double first = std::ceil(lo / step - 1e-9);
  std::vector<double> t;
  for (int k = 0; k <= 4 * std::max(1, count) + 2; ++k) {
    const double v = (first + k) * step;
    if (!(v <= hi + 1e-9 * step)) break;
    t.push_back(v);
  }
  return t;
}

void write_plot_png(const std::string& path, const PlotSpec& spec, int width, int height) {
  double x0 = std::numeric_limits<double>::infinity(), x1 = -x0, y0 = x0, y1 = -x0;
  for (const PlotSeries& s : spec.series) {
    if (s.x.size() != s.y.size()) {
      throw InputError(path + ": plot series '" + s.name + "' has " + std::to_string(s.x.size()) + " x and " +
                       std::to_string(s.y.size()) + " y values");
    }
    for (std::size_t i = 0; i < s.x.size(); ++i) {
      if (!std::isfinite(s.x[i]) || !std::isfinite(s.y[i])) {
        continue;
      }
      x0 = std::min(x0, s.x[i]), x1 = std::max(x1, s.x[i]);
      y0 = std::min(y0, s.y[i]), y1 = std::max(y1, s.y[i]);
    }
  }
  if (spec.target) {
    y0 = std::min(y0, *spec.target), y1 = std::max(y1, *spec.target);
  }
  if (!std::isfinite(x0)) {
    x0 = 0.0, x1 = 1.0, y0 = 0.0, y1 = 1.0;  // nothing to draw: empty axes
  }
  y0 = spec.y_min.value_or(std::min(0.0, y0));
  y1 = spec.y_max.value_or(y1 + 0.05 * (y1 - y0));
  if (!(x1 > x0)) x1 = x0 + 1.0;
  if (!(y1 > y0)) y1 = y0 + 1.0;

  cv::Mat img(height, width, CV_8UC3, cv::Scalar(255, 255, 255));
  const int left = 70, right = 20, top = 36, bottom = 52;
  const cv::Rect area(left, top, width - left - right, height - top - bottom);
  const auto px = [&](double x) { return area.x + static_cast<int>(std::lround((x - x0) / (x1 - x0) * area.width)); };
  const auto py = [&](double y) {
    return area.y + area.height - static_cast<int>(std::lround((y - y0) / (y1 - y0) * area.height));
  };
  const int font = cv::FONT_HERSHEY_SIMPLEX;
  const cv::Scalar ink(40, 40, 40), grid(225, 225, 225);
  const auto xt = nice_ticks(x0, x1, 8), yt = nice_ticks(y0, y1, 5);
  const double xs = xt.size() > 1 ? xt[1] - xt[0] : 1.0, ys = yt.size() > 1 ? yt[1] - yt[0] : 1.0;
  for (const double v : xt) {
    cv::line(img, {px(v), area.y}, {px(v), area.y + area.height}, grid, 1);
    const std::string l = tick_label(v, xs);
    cv::putText(img, l, {px(v) - 4 * static_cast<int>(l.size()), area.y + area.height + 18}, font, 0.42, ink, 1,
                cv::LINE_AA);
  }
  for (const double v : yt) {
    cv::line(img, {area.x, py(v)}, {area.x + area.width, py(v)}, grid, 1);
    const std::string l = tick_label(v, ys);
    cv::putText(img, l, {area.x - 10 - 8 * static_cast<int>(l.size()), py(v) + 4}, font, 0.42, ink, 1, cv::LINE_AA);
  }
  cv::rectangle(img, area, ink, 1);
  cv::putText(img, spec.title, {left, 24}, font, 0.6, ink, 1, cv::LINE_AA);
  cv::putText(img, spec.x_label, {area.x + area.width / 2 - 4 * static_cast<int>(spec.x_label.size()), height - 12},
              font, 0.45, ink, 1, cv::LINE_AA);
  cv::Mat ylab(24, 8 * static_cast<int>(spec.y_label.size()) + 10, CV_8UC3, cv::Scalar(255, 255, 255));
  cv::putText(ylab, spec.y_label, {4, 17}, font, 0.45, ink, 1, cv::LINE_AA);
  cv::rotate(ylab, ylab, cv::ROTATE_90_COUNTERCLOCKWISE);
  const int ly = std::max(0, area.y + area.height / 2 - ylab.rows / 2);
  if (ly + ylab.rows <= img.rows && ylab.cols <= left) {
    ylab.copyTo(img(cv::Rect(2, ly, ylab.cols, ylab.rows)));
  }
  if (spec.target) {
    const int y = py(*spec.target);
    for (int x = area.x; x < area.x + area.width; x += 12) {
      cv::line(img, {x, y}, {std::min(x + 6, area.x + area.width), y}, cv::Scalar(60, 60, 200), 1, cv::LINE_AA);
    }
    if (!spec.target_label.empty()) {
      cv::putText(img, spec.target_label, {area.x + 6, y - 5}, font, 0.4, cv::Scalar(60, 60, 200), 1, cv::LINE_AA);
    }
  }
  for (const PlotSeries& s : spec.series) {
    // A gap in x much larger than the usual step (samples missing) breaks the line.
    std::vector<double> dx;
    for (std::size_t i = 1; i < s.x.size(); ++i) {
      if (std::isfinite(s.x[i]) && std::isfinite(s.x[i - 1])) dx.push_back(s.x[i] - s.x[i - 1]);
    }
    double gap = std::numeric_limits<double>::infinity();
    if (dx.size() >= 3) {
      std::nth_element(dx.begin(), dx.begin() + static_cast<std::ptrdiff_t>(dx.size() / 2), dx.end());
      gap = 5.0 * dx[dx.size() / 2];
    }
    bool have = false;
    cv::Point last;
    double last_x = 0.0;
    for (std::size_t i = 0; i < s.x.size(); ++i) {
      if (!std::isfinite(s.x[i]) || !std::isfinite(s.y[i])) {
        have = false;
        continue;
      }
      const cv::Point p(px(s.x[i]), py(std::clamp(s.y[i], y0, y1)));
      if (have && s.x[i] - last_x <= gap) {
        cv::line(img, last, p, s.colour, 1, cv::LINE_AA);
      }
      last = p;
      last_x = s.x[i];
      have = true;
    }
  }
  // The legend: top right inside the plot, on white.
  int legend_w = 0;
  for (const PlotSeries& s : spec.series) legend_w += 8 * static_cast<int>(s.name.size()) + 34;
  int lx = area.x + area.width - 8 - legend_w;
  const int ly_text = area.y + 18;
  if (!spec.series.empty()) {
    cv::rectangle(img, cv::Rect(lx - 4, area.y + 4, legend_w + 4, 20), cv::Scalar(255, 255, 255), cv::FILLED);
  }
  for (const PlotSeries& s : spec.series) {
    cv::line(img, {lx, ly_text - 4}, {lx + 20, ly_text - 4}, s.colour, 2, cv::LINE_AA);
    cv::putText(img, s.name, {lx + 24, ly_text}, font, 0.42, ink, 1, cv::LINE_AA);
    lx += 8 * static_cast<int>(s.name.size()) + 34;
  }
  write_image(path, img);
}

void write_report_index(const std::string& dir, const std::string& title, const std::vector<ReportTable>& tables,
                        const std::vector<ReportFigure>& figures, const std::vector<std::string>& data_files) {
  const std::string path = (std::filesystem::path(dir) / "index.html").string();
  std::ofstream f(path);
  if (!f) {
    throw InputError("cannot write '" + path + "' (check the directory and its permissions)");
  }
  f << "<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>" << html(title) << "</title>\n"
    << "<style>body{font-family:sans-serif;margin:2em;max-width:1000px}table{border-collapse:collapse;margin:"
       "1em 0}td,th{border:1px solid #ccc;padding:4px 8px;text-align:right}th{background:#f3f3f3}td:first-child,"
       "th:first-child{text-align:left}figure{margin:1.5em 0}img{max-width:100%;border:1px solid #ddd}"
       "figcaption{color:#444;font-size:90%}</style></head><body>\n"
    << "<h1>" << html(title) << "</h1>\n";
  for (const ReportTable& t : tables) {
    f << "<h2>" << html(t.title) << "</h2>\n<table><tr>";
    for (const auto& h : t.header) {
      f << "<th>" << html(h) << "</th>";
    }
    f << "</tr>\n";
    for (const auto& row : t.rows) {
      f << "<tr>";
      for (const auto& c : row) {
        f << "<td>" << html(c) << "</td>";
      }
      f << "</tr>\n";
    }
    f << "</table>\n";
  }
  for (const ReportFigure& fig : figures) {
    f << "<figure><img src=\"" << html(fig.file) << "\" alt=\"" << html(fig.caption) << "\"><figcaption>"
      << html(fig.caption) << "</figcaption></figure>\n";
  }
  if (!data_files.empty()) {
    f << "<h2>Data</h2>\n<ul>\n";
    for (const auto& d : data_files) {
      f << "<li><a href=\"" << html(d) << "\">" << html(d) << "</a></li>\n";
    }
    f << "</ul>\n";
  }
  f << "</body></html>\n";
  f.flush();
  if (!f) {
    throw InputError("writing '" + path + "' failed");
  }
}

}  // namespace ts::io
