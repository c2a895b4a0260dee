#include <catch2/catch.hpp>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>

#include "ts/io/csv.hpp"
#include "ts/io/errors.hpp"

using ts::io::InputError;
using ts::io::read_csv;

namespace {
std::string write_temp(const std::string& name, const std::string& text) {
  auto path = (std::filesystem::temp_directory_path() / name).string();
  std::ofstream(path, std::ios::binary) << text;
  return path;
}
}  // namespace

TEST_CASE("read_csv: quoted fields, doubled quotes, CRLF and blank lines", "[io][csv]") {
  const auto path =
      write_temp("ts_csv_ok.csv", "ref, cur ,x\r\n\"a,b.png\",\"say \"\"hi\"\"\",1.5\r\n\r\nc.png,d.png,-2\n");
  const auto t = read_csv(path);
  REQUIRE(t.header == std::vector<std::string>{"ref", "cur", "x"});
  REQUIRE(t.rows.size() == 2);
  CHECK(t.rows[0][0] == "a,b.png");
  CHECK(t.rows[0][1] == "say \"hi\"");
  CHECK(t.number(0, t.column("x")) == 1.5);
  CHECK(t.number(1, 2) == -2.0);
  CHECK(t.lines == std::vector<int>{2, 4});
  CHECK(ts::io::csv_field("a,b") == "\"a,b\"");
  CHECK(ts::io::csv_field("say \"x\"") == "\"say \"\"x\"\"\"");
  CHECK(ts::io::csv_field("plain.png") == "plain.png");
}

TEST_CASE("read_csv: errors name the file, the line and the field", "[io][csv]") {
  CHECK_THROWS_WITH(read_csv(write_temp("ts_csv_count.csv", "a,b\n1,2\n3\n")),
                    Catch::Contains("ts_csv_count.csv:3: 1 fields, but the header has 2"));
  CHECK_THROWS_WITH(read_csv(write_temp("ts_csv_quote.csv", "a,b\n\"1,2\n")),
                    Catch::Contains("ts_csv_quote.csv:2: a quoted field is never closed"));
  CHECK_THROWS_WITH(read_csv(write_temp("ts_csv_empty.csv", "")), Catch::Contains("empty"));
  const auto t = read_csv(write_temp("ts_csv_num.csv", "x,y\n1e999,nan\n 4 ,\n"));
  CHECK_THROWS_WITH(t.number(0, 0), Catch::Contains("ts_csv_num.csv:2: column 'x' is '1e999', not a finite number"));
  CHECK_THROWS_WITH(t.number(0, 1), Catch::Contains("column 'y' is 'nan'"));
  CHECK(t.number(1, 0) == 4.0);
  CHECK_THROWS_AS(t.number(1, 1), InputError);
  CHECK_THROWS_WITH(t.column("z"), Catch::Contains("no column 'z' in the header (it has: x,y)"));
  CHECK_THROWS_AS(read_csv("/nonexistent/x.csv"), InputError);
}
