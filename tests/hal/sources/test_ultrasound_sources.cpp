#include <catch2/catch.hpp>
#include <filesystem>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "ts/hal/sources/ultrasound_sources.hpp"
#include "ts/io/errors.hpp"
#include "ts/io/image_files.hpp"
#include "ts/io/scan_record.hpp"

using namespace ts;
using namespace ts::hal;

namespace {

cv::Mat noise(int w, int h, int seed, int type = CV_8UC3) {
  cv::Mat m(h, w, type);
  cv::theRNG().state = static_cast<std::uint64_t>(seed);
  cv::randu(m, 0, 256);
  return m;
}

}  // namespace

TEST_CASE("crop text: X,Y,WxH; anything else named", "[hal][sources]") {
  CHECK(sources::parse_crop("120,60,400x480") == cv::Rect(120, 60, 400, 480));
  CHECK_THROWS_WITH(sources::parse_crop("120,60,400"), Catch::Contains("expected X,Y,WxH"));
  CHECK_THROWS_WITH(sources::parse_crop("-1,0,4x4"), Catch::Contains("'-1,0,4x4'"));
  CHECK_THROWS_WITH(sources::parse_crop("0,0,4x4junk"), Catch::Contains("expected"));
  CHECK_THROWS_WITH(sources::open_ultrasound_source("usb:0"), Catch::Contains("unknown kind 'usb'"));
}

TEST_CASE("ultrasound video source: the B-mode crop of each frame, grey, then the end", "[hal][sources]") {
  const auto dir = std::filesystem::temp_directory_path() / "ts_us_video";
  std::filesystem::create_directories(dir);
  const std::string file = (dir / "us.mkv").string();
  std::vector<cv::Mat> frames;
  {
    cv::VideoWriter w(file, cv::VideoWriter::fourcc('F', 'F', 'V', '1'), 30.0, cv::Size(80, 60));
    REQUIRE(w.isOpened());
    for (int k = 0; k < 3; ++k) {
      frames.push_back(noise(80, 60, 40 + k));
      w.write(frames.back());
    }
  }
  sources::UltrasoundSourceOptions o;
  o.crop = {10, 5, 50, 40};
  o.lateral_spacing_m = 0.0003;
  auto s = sources::open_ultrasound_source("video:" + file, o);
  REQUIRE(s->configure().is_ok());
  REQUIRE(s->activate().is_ok());
  const UltrasoundInfo info = s->info();
  CHECK((info.width_px == 50 && info.height_px == 40 && info.lateral_spacing_m == 0.0003 && info.rate_hz == 30.0));
  UltrasoundFrame f;
  f.image.reset(50, 40, 1);
  for (std::size_t k = 0; k < 3; ++k) {
    REQUIRE(s->grab(f, 0).is_ok());
    cv::Mat want;
    cv::cvtColor(frames[k](o.crop), want, cv::COLOR_BGR2GRAY);
    CHECK(f.sequence == k);
    CHECK(cv::norm(io::mat_of(f.image), want, cv::NORM_INF) == 0.0);
  }
  CHECK(s->grab(f, 0).code() == StatusCode::deactivate);

  o.crop = {40, 30, 50, 40};
  auto outside = sources::open_ultrasound_source("video:" + file, o);
  CHECK_THAT(std::string(outside->configure().reason()), Catch::Contains("crop 40,30,50x40 falls outside its 80x60"));
  auto missing = sources::open_ultrasound_source("v4l2:/dev/video_ts_grabber");
  CHECK_THAT(std::string(missing->configure().reason()), Catch::Contains("no device '/dev/video_ts_grabber'"));
}

TEST_CASE("ultrasound record source: a recording's frames with their times", "[hal][sources]") {
  const auto path = (std::filesystem::temp_directory_path() / "ts_us_record.tsrec").string();
  std::vector<cv::Mat> us;
  {
    io::ScanRecorder rec(path, {{"kind", "tissue-scan scan"}});
    for (int k = 0; k < 4; ++k) {
      us.push_back(noise(20, 40, 70 + k, CV_8UC1));
      REQUIRE(rec.ultrasound(k * 40'000'000, {static_cast<std::uint64_t>(k + 1), k * 40'000'000, k > 0, us.back()}));
      REQUIRE(rec.event(k * 40'000'000, "x"));
    }
    REQUIRE(rec.close());
  }
  auto s = sources::open_ultrasound_source("record:" + path);
  REQUIRE(s->configure().is_ok());
  REQUIRE(s->activate().is_ok());
  UltrasoundFrame f;
  f.image.reset(20, 40, 1);
  for (int k = 0; k < 4; ++k) {
    REQUIRE(s->grab(f, 0).is_ok());
    CHECK(f.sequence == static_cast<std::uint64_t>(k + 1));
    CHECK(f.capture_ns == k * 40'000'000);
    CHECK(cv::norm(io::mat_of(f.image), us[static_cast<std::size_t>(k)], cv::NORM_INF) == 0.0);
  }
  CHECK(s->grab(f, 0).code() == StatusCode::deactivate);
  UltrasoundFrame wrong;
  wrong.image.reset(8, 8, 1);
  CHECK_THAT(std::string(s->grab(wrong, 0).reason()), Catch::Contains("must be 20x40 grey"));
}
