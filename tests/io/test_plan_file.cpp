#include <catch2/catch.hpp>
#include <filesystem>

#include "ts/io/errors.hpp"
#include "ts/io/plan_file.hpp"

using namespace ts;

TEST_CASE("plan file: written and read back; bad points and tasks are named", "[io][plan]") {
  const std::string path = (std::filesystem::temp_directory_path() / "ts_plan.yaml").string();
  io::PlanFile p;
  p.image = "ref.png";
  p.image_width = 720;
  p.image_height = 576;
  p.points = io::parse_points("10,20;30.5,40.25", "--points");
  p.task = "hold";
  io::write_plan_file(path, p);
  const auto q = io::read_plan_file(path);
  REQUIRE(q.points.size() == 2);
  CHECK(q.points[1].x() == 30.5);
  CHECK(q.points[1].y() == 40.25);
  CHECK(q.task == "hold");
  CHECK(q.image_width == 720);
  CHECK_THROWS_WITH(io::parse_points("1,2;3", "--points"), Catch::Contains("'3' is not a point"));
  CHECK_THROWS_WITH(io::parse_points("", "--points"), Catch::Contains("no points"));
  p.points.emplace_back(800.0, 10.0);
  CHECK_THROWS_WITH(io::write_plan_file(path, p), Catch::Contains("point 3"));
  p.points.pop_back();
  p.task = "zigzag";
  CHECK_THROWS_WITH(io::write_plan_file(path, p), Catch::Contains("'zigzag'"));
  // A missing file or folder: the system's reason, named with the path.
  p.task = "hold";
  CHECK_THROWS_WITH(io::read_plan_file("/nonexistent/plan.yaml"),
                    Catch::Contains("cannot open plan '/nonexistent/plan.yaml': No such file or directory"));
  CHECK_THROWS_WITH(
      io::write_plan_file("/nonexistent/dir/plan.yaml", p),
      Catch::Contains("cannot write plan '/nonexistent/dir/plan.yaml': folder '/nonexistent/dir': No such "
                      "file or directory"));
}
