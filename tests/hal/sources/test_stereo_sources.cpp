#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/videoio.hpp>

#include "ts/hal/sources/stereo_sources.hpp"
#include "ts/io/errors.hpp"
#include "ts/io/image_files.hpp"
#include "ts/io/scan_record.hpp"

using namespace ts;
using namespace ts::hal;

namespace {

std::filesystem::path temp_dir(const std::string& name) {
  auto d = std::filesystem::temp_directory_path() / name;
  std::filesystem::remove_all(d);
  std::filesystem::create_directories(d);
  return d;
}

cv::Mat noise(int w, int h, int seed) {
  cv::Mat m(h, w, CV_8UC3);
  cv::theRNG().state = static_cast<std::uint64_t>(seed);
  cv::randu(m, 0, 256);
  return m;
}

StereoFrame frame_for(const CameraInfo& info) {
  StereoFrame f;
  f.left.reset(info.width_px, info.height_px, 3);
  f.right.reset(info.width_px, info.height_px, 3);
  return f;
}

std::unique_ptr<sources::StereoSource> started(const std::string& spec, sources::StereoSourceOptions o = {}) {
  auto s = sources::open_stereo_source(spec, o);
  const Status c = s->configure();
  INFO(std::string(c.reason()));
  REQUIRE(c.is_ok());
  REQUIRE(s->activate().is_ok());
  return s;
}

}  // namespace

TEST_CASE("DropOldestQueue: full means the oldest goes, counted; pop waits and times out", "[hal][sources]") {
  sources::DropOldestQueue<int> q(4);
  for (int i = 0; i < 6; ++i) q.push(i);
  CHECK(q.dropped() == 2);
  int v = -1;
  for (int want = 2; want < 6; ++want) {
    REQUIRE(q.pop(v, 1'000'000));
    CHECK(v == want);
  }
  CHECK_FALSE(q.pop(v, 2'000'000));
  q.close();
  CHECK_FALSE(q.pop(v, 1'000'000'000));  // closed and empty: at once
}

TEST_CASE("stereo source specs: kinds and mistakes named", "[hal][sources]") {
  const auto s = sources::parse_stereo_source("v4l2:/dev/video0,/dev/video1");
  CHECK((s.kind == "v4l2" && s.first == "/dev/video0" && s.second == "/dev/video1"));
  CHECK(sources::parse_stereo_source("record:/tmp/a,b.tsrec").first == "/tmp/a,b.tsrec");
  CHECK_THROWS_WITH(sources::parse_stereo_source("webcam:0"), Catch::Contains("unknown kind 'webcam'"));
  CHECK_THROWS_WITH(sources::parse_stereo_source("/dev/video0"), Catch::Contains("expected v4l2:DEV"));
  CHECK_THROWS_WITH(sources::parse_stereo_source("images:left_%d.png"), Catch::Contains("a left and a right pattern"));
  CHECK_THROWS_WITH(sources::parse_stereo_source("video:a.mkv,"), Catch::Contains("empty"));
  CHECK_THROWS_WITH(sources::parse_stereo_source("video:a,b,c"), Catch::Contains("at most two"));
}

TEST_CASE("images source: the pairs as written, timestamps at the rate, then the end", "[hal][sources]") {
  const auto d = temp_dir("ts_src_images");
  std::vector<cv::Mat> ls, rs;
  for (int k = 1; k <= 3; ++k) {  // starts at 1: the source finds it
    ls.push_back(noise(37, 21, k));
    rs.push_back(noise(37, 21, 10 + k));
    char name[32];
    std::snprintf(name, sizeof name, "l_%03d.png", k);
    cv::imwrite((d / name).string(), ls.back());
    std::snprintf(name, sizeof name, "r_%03d.png", k);
    cv::imwrite((d / name).string(), rs.back());
  }
  sources::StereoSourceOptions o;
  o.rate_hz = 20.0;
  auto s = started("images:" + (d / "l_%03d.png").string() + "," + (d / "r_%03d.png").string(), o);
  const CameraInfo info = s->info();
  CHECK((info.width_px == 37 && info.height_px == 21 && info.rate_hz == 20.0 && !info.rectified));
  StereoFrame f = frame_for(info);
  for (std::size_t k = 0; k < 3; ++k) {
    REQUIRE(s->grab(f, 0).is_ok());
    CHECK(f.sequence == k);
    CHECK(f.capture_ns == static_cast<std::int64_t>(k) * 50'000'000);
    CHECK(cv::norm(io::mat_of(f.left), ls[k], cv::NORM_INF) == 0.0);
    CHECK(cv::norm(io::mat_of(f.right), rs[k], cv::NORM_INF) == 0.0);
  }
  const Status end = s->grab(f, 0);
  CHECK(end.code() == StatusCode::deactivate);
  CHECK_THAT(std::string(end.reason()), Catch::Contains("end of the sequence"));
  // Wrong buffers, a bad pattern, a missing first image.
  StereoFrame small;
  small.left.reset(8, 8, 3);
  small.right.reset(8, 8, 3);
  CHECK_THAT(std::string(s->grab(small, 0).reason()), Catch::Contains("must be 37x21 BGR"));
  auto bad = sources::open_stereo_source("images:" + (d / "l.png").string() + "," + (d / "r_%d.png").string());
  CHECK_THAT(std::string(bad->configure().reason()), Catch::Contains("exactly one integer conversion"));
  auto missing = sources::open_stereo_source("images:" + (d / "x_%d.png").string() + "," + (d / "r_%03d.png").string());
  CHECK_THAT(std::string(missing->configure().reason()), Catch::Contains("x_1.png"));
}

TEST_CASE("video source: a side-by-side file and a pair of files (lossless FFV1), then the end", "[hal][sources]") {
  const auto d = temp_dir("ts_src_video");
  const int fourcc = cv::VideoWriter::fourcc('F', 'F', 'V', '1');
  std::vector<cv::Mat> ls, rs;
  {
    cv::VideoWriter sbs((d / "sbs.mkv").string(), fourcc, 25.0, cv::Size(64, 24));
    cv::VideoWriter wl((d / "l.mkv").string(), fourcc, 25.0, cv::Size(32, 24));
    cv::VideoWriter wr((d / "r.mkv").string(), fourcc, 25.0, cv::Size(32, 24));
    REQUIRE((sbs.isOpened() && wl.isOpened() && wr.isOpened()));
    for (int k = 0; k < 4; ++k) {
      ls.push_back(noise(32, 24, 100 + k));
      rs.push_back(noise(32, 24, 200 + k));
      cv::Mat both;
      cv::hconcat(ls.back(), rs.back(), both);
      sbs.write(both);
      wl.write(ls.back());
      wr.write(rs.back());
    }
  }
  for (const std::string& spec :
       {"video:" + (d / "sbs.mkv").string(), "video:" + (d / "l.mkv").string() + "," + (d / "r.mkv").string()}) {
    INFO(spec);
    auto s = started(spec);
    CHECK((s->info().width_px == 32 && s->info().height_px == 24 && s->info().rate_hz == 25.0));
    StereoFrame f = frame_for(s->info());
    for (std::size_t k = 0; k < 4; ++k) {
      REQUIRE(s->grab(f, 0).is_ok());
      CHECK(f.sequence == k);
      CHECK(cv::norm(io::mat_of(f.left), ls[k], cv::NORM_INF) == 0.0);
      CHECK(cv::norm(io::mat_of(f.right), rs[k], cv::NORM_INF) == 0.0);
    }
    CHECK(s->grab(f, 0).code() == StatusCode::deactivate);
  }
  // Not a video; a missing file.
  const auto txt = d / "notes.mkv";
  { std::ofstream(txt) << "not a video\n"; }
  auto s = sources::open_stereo_source("video:" + txt.string());
  CHECK_THAT(std::string(s->configure().reason()), Catch::Contains("notes.mkv' is not a video"));
  auto m = sources::open_stereo_source("video:" + (d / "none.mkv").string());
  CHECK_THAT(std::string(m->configure().reason()), Catch::Contains("no file"));
}

TEST_CASE("v4l2 source: a missing device is named", "[hal][sources]") {
  auto s = sources::open_stereo_source("v4l2:/dev/video_ts_missing0,/dev/video_ts_missing1");
  const Status c = s->configure();
  CHECK_FALSE(c.is_ok());
  CHECK_THAT(std::string(c.reason()), Catch::Contains("no device '/dev/video_ts_missing0'"));
  CHECK(s->state() == LifecycleState::unconfigured);
}

TEST_CASE("record source: a recording's pairs, bit-exact, with their times and its rectified camera",
          "[hal][sources]") {
  const auto path = (std::filesystem::temp_directory_path() / "ts_src_record.tsrec").string();
  const nlohmann::json meta = {{"kind", "tissue-scan scan"},
                               {"camera",
                                {{"width_px", 40},
                                 {"height_px", 30},
                                 {"rate_hz", 25.0},
                                 {"f_px", 630.5},
                                 {"cx", 20.0},
                                 {"cy", 15.0},
                                 {"baseline_m", 0.00414},
                                 {"doffs", 0.0}}}};
  std::vector<cv::Mat> ls;
  {
    io::ScanRecorder rec(path, meta);
    for (int k = 0; k < 3; ++k) {
      ls.push_back(noise(40, 30, 300 + k));
      REQUIRE(rec.event(k * 40'000'000, "between"));
      REQUIRE(rec.stereo(k * 40'000'000,
                         {static_cast<std::uint64_t>(k + 5), k * 40'000'000 - 1, true, ls.back(), ls.back()}));
    }
    REQUIRE(rec.close());
  }
  auto s = started("record:" + path);
  CHECK(s->info().rectified);
  REQUIRE(s->rectified_camera().has_value());
  CHECK(s->rectified_camera()->f_px == 630.5f);
  StereoFrame f = frame_for(s->info());
  for (int k = 0; k < 3; ++k) {
    REQUIRE(s->grab(f, 0).is_ok());
    CHECK(f.sequence == static_cast<std::uint64_t>(k + 5));
    CHECK(f.capture_ns == k * 40'000'000 - 1);
    CHECK(cv::norm(io::mat_of(f.left), ls[static_cast<std::size_t>(k)], cv::NORM_INF) == 0.0);
  }
  CHECK(s->grab(f, 0).code() == StatusCode::deactivate);
  auto bad = sources::open_stereo_source("record:" + (std::filesystem::temp_directory_path() / "nope.tsrec").string());
  CHECK_THAT(std::string(bad->configure().reason()), Catch::Contains("cannot open"));
}
