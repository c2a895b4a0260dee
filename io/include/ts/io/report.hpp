// Reports of runs (scan, eval): line plots as PNG, drawn with OpenCV (no plotting library on the
// controller PC), and an index.html that shows a run's figures and tables together.
#pragma once

#include <opencv2/core.hpp>

#include <optional>
#include <string>
#include <vector>

namespace ts::io {

struct PlotSeries {
  std::string name;
  cv::Scalar colour{200, 80, 0};  ///< BGR
  std::vector<double> x, y;       ///< same length; NaN y values leave a gap
};

struct PlotSpec {
  std::string title, x_label, y_label;
  std::vector<PlotSeries> series;
  std::optional<double> target;  ///< a dashed horizontal line (e.g. the paper's figure)
  std::string target_label;
  std::optional<double> y_min, y_max;  ///< fixed y range; from the data when unset
};

/// Renders `spec` as a width x height PNG at `path`: axes with round ticks, a light grid, the series
/// as lines, a legend, the target line. Throws InputError naming the path when it cannot be
/// written or when a series' x and y differ in length.
void write_plot_png(const std::string& path, const PlotSpec& spec, int width = 900, int height = 400);

/// "Nice" tick values covering [lo, hi] (about `count` of them: steps of 1, 2 or 5 x 10^k).
[[nodiscard]] std::vector<double> nice_ticks(double lo, double hi, int count = 6);

struct ReportFigure {
  std::string file;  ///< relative to the report directory
  std::string caption;
};

struct ReportTable {
  std::string title;
  std::vector<std::string> header;
  std::vector<std::vector<std::string>> rows;
};

/// Writes dir/index.html: the title, the tables, the figures with their captions, and links to the
/// data files (relative paths). Text is HTML-escaped. Throws InputError naming the file on failure.
void write_report_index(const std::string& dir, const std::string& title, const std::vector<ReportTable>& tables,
                        const std::vector<ReportFigure>& figures, const std::vector<std::string>& data_files);

}  // namespace ts::io
