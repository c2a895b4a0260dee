// `tissue-scan plan --image REF.png -o PLAN.yaml [--points "u1,v1;u2,v2;..."] [--task hold|sweep]
// [--spacing MM] [--speed MM_S]`: the scanning trajectory, drawn on the reference left image.
// Without --points a window opens: left click adds a point, right click removes the last, Enter
// or 's' saves, Esc cancels. Without a display, --points is required.
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <opencv2/highgui.hpp>
#include <opencv2/imgproc.hpp>
#include <string>
#include <vector>

#include "cli.hpp"
#include "ts/io/errors.hpp"
#include "ts/io/image_files.hpp"
#include "ts/io/json_output.hpp"
#include "ts/io/plan_file.hpp"

namespace ts::app {
namespace {

struct PlanOptions {
  std::string image, out, points;
  std::string task = "sweep";
  double spacing_mm = 1.0, speed_mm_s = 2.0;
  bool json = false;
};

struct Clicks {
  std::vector<Eigen::Vector2d> points;
  bool changed = true;
};

void on_mouse(int event, int x, int y, int /*flags*/, void* user) {
  auto* c = static_cast<Clicks*>(user);
  if (event == cv::EVENT_LBUTTONDOWN) {
    c->points.emplace_back(x, y);
    c->changed = true;
  } else if (event == cv::EVENT_RBUTTONDOWN && !c->points.empty()) {
    c->points.pop_back();
    c->changed = true;
  }
}

std::vector<Eigen::Vector2d> draw_in_window(const cv::Mat& image) {
  const char* display = std::getenv("DISPLAY");
  const char* wayland = std::getenv("WAYLAND_DISPLAY");
  if ((display == nullptr || *display == '\0') && (wayland == nullptr || *wayland == '\0')) {
    throw io::InputError(
        "plan: no display to draw on (DISPLAY is not set): pass the polyline with --points "
        "\"u1,v1;u2,v2;...\"");
  }
  const std::string title = "tissue-scan plan: left click adds, right click removes, Enter saves, Esc cancels";
  cv::namedWindow(title, cv::WINDOW_AUTOSIZE);
  Clicks clicks;
  cv::setMouseCallback(title, on_mouse, &clicks);
  for (;;) {
    if (clicks.changed) {
      cv::Mat view = image.clone();
      for (std::size_t i = 0; i < clicks.points.size(); ++i) {
        const cv::Point p(static_cast<int>(clicks.points[i].x()), static_cast<int>(clicks.points[i].y()));
        cv::circle(view, p, 3, cv::Scalar(0, 255, 0), cv::FILLED);
        if (i > 0) {
          cv::line(view,
                   cv::Point(static_cast<int>(clicks.points[i - 1].x()), static_cast<int>(clicks.points[i - 1].y())), p,
                   cv::Scalar(0, 255, 0), 2);
        }
      }
      cv::imshow(title, view);
      clicks.changed = false;
    }
    const int key = cv::waitKey(30);
    if (key == 27) throw io::InputError("plan: cancelled, nothing written");
    if ((key == 13 || key == 10 || key == 's') && !clicks.points.empty()) break;
  }
  cv::destroyWindow(title);
  return clicks.points;
}

int run_plan(const PlanOptions& o) {
  const cv::Mat image = io::load_bgr(o.image);
  io::PlanFile plan;
  plan.image = o.image;
  plan.image_width = image.cols;
  plan.image_height = image.rows;
  plan.points = o.points.empty() ? draw_in_window(image) : io::parse_points(o.points, "--points");
  plan.task = o.task;
  plan.spacing_mm = o.spacing_mm;
  plan.speed_mm_s = o.speed_mm_s;
  io::write_plan_file(o.out, plan);
  if (o.json) {
    io::emit_json_object({{"points", plan.points.size()}, {"task", plan.task}, {"image", o.image}, {"output", o.out}});
  } else {
    std::printf("%s: %zu points on %s (%dx%d), task %s, spacing %.2f mm, speed %.2f mm/s\n", o.out.c_str(),
                plan.points.size(), o.image.c_str(), image.cols, image.rows, plan.task.c_str(), plan.spacing_mm,
                plan.speed_mm_s);
  }
  return kExitOk;
}

}  // namespace

Subcommand plan_subcommand() {
  return {"plan", "Draw the scanning trajectory on the reference left image and save it", [](CLI::App& sub) -> Action {
            auto o = std::make_shared<PlanOptions>();
            sub.add_option("--image", o->image, "The reference (rectified) left image")->required();
            sub.add_option("-o,--output", o->out, "Plan file to write (YAML)")->required();
            sub.add_option("--points", o->points, "The polyline as \"u1,v1;u2,v2;...\" (pixels), instead of a window")
                ->check(parses_as("POINTS", [](const std::string& t) { return io::parse_points(t, "--points"); }));
            sub.add_option("--task", o->task, "hold (keep scanning the first point) or sweep (follow the polyline)")
                ->check(CLI::IsMember({"hold", "sweep"}))
                ->capture_default_str();
            sub.add_option("--spacing", o->spacing_mm, "Waypoint spacing along the surface (mm)")
                ->check(CLI::Range(0.05, 20.0))
                ->capture_default_str();
            sub.add_option("--speed", o->speed_mm_s, "Sweep speed (mm/s)")
                ->check(CLI::Range(0.1, 50.0))
                ->capture_default_str();
            sub.add_flag("--json", o->json, "Print one JSON object on stdout");
            return [o] { return run_plan(*o); };
          }};
}

}  // namespace ts::app
