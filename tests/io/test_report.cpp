// Report plots and the index page.
#include <opencv2/imgcodecs.hpp>

#include <catch2/catch.hpp>

#include <cmath>
#include <filesystem>
#include <string>

#include "ts/io/errors.hpp"
#include "ts/io/report.hpp"

using namespace ts;

TEST_CASE("report: nice ticks cover the range in steps of 1, 2 or 5 x 10^k", "[io][report]") {
  const auto t = io::nice_ticks(0.0, 0.83, 5);
  REQUIRE(t.size() >= 4);
  CHECK(t.front() == Approx(0.0));
  CHECK(t[1] - t[0] == Approx(0.2));
  CHECK(t.back() <= 0.83 + 1e-9);
  const auto u = io::nice_ticks(-3.0, 27.0, 6);
  CHECK(u[1] - u[0] == Approx(5.0));
  CHECK(io::nice_ticks(1.0, 1.0).size() == 1);
  // Exact multiples, not accumulated sums.
  CHECK(io::nice_ticks(0.0, 1.0, 10)[3] == 3 * 0.1);
}

TEST_CASE("report: nice ticks end on a range far below the offset's resolution", "[io][report]") {
  // A step of 1e4 at 1e20 is below one ulp (16384): accumulating it would never reach the end.
  const auto t = io::nice_ticks(1e20, 1e20 + 1e5, 8);
  CHECK(!t.empty());
  CHECK(t.size() <= 34);
  for (const double v : t) CHECK(std::isfinite(v));
}

TEST_CASE("report: a plot is drawn with its series and target line; bad series are refused", "[io][report]") {
  const auto dir = std::filesystem::temp_directory_path() / "ts_test_report";
  std::filesystem::create_directories(dir);
  io::PlotSpec spec;
  spec.title = "NCC";
  spec.x_label = "time (s)";
  spec.y_label = "NCC";
  io::PlotSeries s{"with motion compensation", cv::Scalar(200, 80, 0), {}, {}};
  for (int i = 0; i <= 100; ++i) {
    s.x.push_back(0.3 * i);
    s.y.push_back(0.8 + 0.1 * std::sin(0.2 * i));
  }
  spec.series.push_back(s);
  spec.target = 0.85;
  spec.target_label = "target";
  const std::string path = (dir / "plot.png").string();
  io::write_plot_png(path, spec, 640, 320);
  const cv::Mat img = cv::imread(path);
  REQUIRE(!img.empty());
  CHECK(img.cols == 640);
  CHECK(img.rows == 320);
  int series_px = 0, target_px = 0;
  for (int y = 0; y < img.rows; ++y) {
    for (int x = 0; x < img.cols; ++x) {
      const cv::Vec3b& p = img.at<cv::Vec3b>(y, x);
      series_px += p[0] > 150 && p[1] < 120 && p[2] < 60;
      target_px += p[2] > 150 && p[0] < 120 && p[1] < 120;
    }
  }
  CHECK(series_px > 300);
  CHECK(target_px > 100);
  spec.series[0].y.pop_back();
  CHECK_THROWS_AS(io::write_plot_png(path, spec), io::InputError);
  // The index shows the figure and escapes text.
  io::write_report_index(dir.string(), "scan <seed 1>", {{"Results", {"measure", "mean"}, {{"NCC", "0.83"}}}},
                         {{"plot.png", "NCC over time"}}, {"scan.json"});
  const std::string html = io::read_text_file((dir / "index.html").string());
  CHECK_THAT(html, Catch::Contains("scan &lt;seed 1&gt;") && Catch::Contains("<img src=\"plot.png\"") &&
                       Catch::Contains("<td>0.83</td>") && Catch::Contains("href=\"scan.json\""));
  std::filesystem::remove_all(dir);
}
