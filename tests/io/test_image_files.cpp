#include <catch2/catch.hpp>
#include <cmath>
#include <cstring>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include "ts/io/errors.hpp"
#include "ts/io/image_files.hpp"

TEST_CASE("PFM files follow the Middlebury convention exactly", "[io][pfm]") {
  ts::Image<float> m(3, 2);
  m.at(0, 0) = 1.5f;
  m.at(1, 0) = -1.0f;  // no estimate
  m.at(2, 0) = 2.0f;
  m.at(0, 1) = 10.0f;
  m.at(1, 1) = 11.0f;
  m.at(2, 1) = 12.25f;
  ts::io::write_pfm("ts_test.pfm", m.cview());
  std::ifstream f("ts_test.pfm", std::ios::binary);
  const std::vector<char> bytes((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  const std::string header = "Pf\n3 2\n-1.0\n";
  REQUIRE(bytes.size() == header.size() + 6 * 4);
  CHECK(std::string(bytes.begin(), bytes.begin() + static_cast<std::ptrdiff_t>(header.size())) == header);
  float data[6];
  std::memcpy(data, bytes.data() + header.size(), sizeof data);
  CHECK(data[0] == 10.0f);  // bottom row first
  CHECK(data[2] == 12.25f);
  CHECK(data[3] == 1.5f);
  CHECK(std::isinf(data[4]));
  CHECK(data[4] > 0);
  const auto back = ts::io::read_pfm("ts_test.pfm");
  CHECK(back.at(2, 1) == 12.25f);
  CHECK(back.at(0, 0) == 1.5f);
  std::remove("ts_test.pfm");
}

TEST_CASE("Malformed PFM and image files give clear errors", "[io][pfm]") {
  {
    std::ofstream f("ts_bad.pfm", std::ios::binary);
    f << "PF\n3 2\n-1.0\n";
  }
  CHECK_THROWS_WITH(ts::io::read_pfm("ts_bad.pfm"), Catch::Contains("not a grey PFM"));
  {
    std::ofstream f("ts_bad.pfm", std::ios::binary);
    f << "Pf\n3 2\n-1.0\n1234";
  }
  CHECK_THROWS_WITH(ts::io::read_pfm("ts_bad.pfm"), Catch::Contains("truncated"));
  std::remove("ts_bad.pfm");
  CHECK_THROWS_WITH(ts::io::load_gray("/nonexistent/left.png"), Catch::Contains("/nonexistent/left.png"));
  CHECK_THROWS_AS(ts::io::write_pfm("/nonexistent/dir/out.pfm", ts::Image<float>(2, 2).cview()), ts::io::InputError);
}
