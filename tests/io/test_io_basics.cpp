#include <catch2/catch.hpp>
#include <fstream>
#include <string>

#include "ts/io/errors.hpp"
#include "ts/io/json_output.hpp"

TEST_CASE("read_text_file names the missing file", "[io]") {
  try {
    (void)ts::io::read_text_file("/nonexistent/dir/calibration.yaml");
    FAIL("expected InputError");
  } catch (const ts::io::InputError& e) {
    const std::string msg = e.what();
    CHECK(msg.find("/nonexistent/dir/calibration.yaml") != std::string::npos);
    CHECK(msg.find("No such file") != std::string::npos);
  }
}

TEST_CASE("read_text_file returns the bytes of a file", "[io]") {
  const std::string path = "ts_io_test_file.txt";
  {
    std::ofstream out(path, std::ios::binary);
    out << "line 1\nline 2\n";
  }
  CHECK(ts::io::read_text_file(path) == "line 1\nline 2\n");
  std::remove(path.c_str());
}

TEST_CASE("emit_json_object accepts objects only", "[io]") {
  CHECK_THROWS_AS(ts::io::emit_json_object(nlohmann::json::array()), std::logic_error);
  CHECK_THROWS_AS(ts::io::emit_json_object(nlohmann::json(3)), std::logic_error);
}
