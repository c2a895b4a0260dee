#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>
#include <random>

#include "ts/io/crc32.hpp"
#include "ts/io/errors.hpp"
#include "ts/io/recording.hpp"
#include "ts/io/scan_record.hpp"

using namespace ts;

namespace {

std::string temp_path(const std::string& name) { return (std::filesystem::temp_directory_path() / name).string(); }

std::vector<std::uint8_t> body(std::size_t n, std::uint32_t seed) {
  std::mt19937 rng(seed);
  std::vector<std::uint8_t> b(n);
  for (auto& x : b) x = static_cast<std::uint8_t>(rng());
  return b;
}

/// Writes 50 records of 1-3000 bytes at 0.1 s steps (chunks of 1 s: 5 chunks), closed or not.
std::string write_sample(const std::string& name, bool close_it) {
  std::string path = temp_path(name);
  io::RecordingOptions opt;
  opt.chunk_ns = 1'000'000'000;
  auto* w = new io::RecordingWriter(path, {{"run", "test"}, {"seed", 7}}, opt);
  for (int i = 0; i < 50; ++i) {
    const auto b = body(1 + static_cast<std::size_t>(i) * 61, static_cast<std::uint32_t>(i));
    REQUIRE(w->add(static_cast<std::uint16_t>(i % 5), std::int64_t{i} * 100'000'000, b));
  }
  if (close_it) {
    REQUIRE(w->close());
    delete w;
  } else {
    REQUIRE(w->flush());
    // Leak the writer's descriptor on purpose: the file is left as a killed process leaves it
    // (chunks written, no index). The destructor would close it properly.
    ::operator delete(static_cast<void*>(w));
  }
  return path;
}

void check_records(const io::RecordingReader& r, std::size_t chunks) {
  std::vector<io::Record> recs;
  int i = 0;
  for (std::size_t c = 0; c < chunks; ++c) {
    r.read_chunk(c, recs);
    for (const auto& rec : recs) {
      CHECK(rec.type == i % 5);
      CHECK(rec.t_ns == std::int64_t{i} * 100'000'000);
      CHECK(rec.bytes == body(1 + static_cast<std::size_t>(i) * 61, static_cast<std::uint32_t>(i)));
      ++i;
    }
  }
  CHECK(i == static_cast<int>(r.records()));
}

void truncate_to(const std::string& path, std::uintmax_t size) { std::filesystem::resize_file(path, size); }

}  // namespace

TEST_CASE("crc32: the CRC-32/BZIP2 check value, and continuation", "[io][recording]") {
  const std::string s = "123456789";
  const std::span<const std::uint8_t> b(reinterpret_cast<const std::uint8_t*>(s.data()), s.size());
  CHECK(io::crc32_bzip2(b) == 0xFC891918u);
  CHECK(io::crc32_bzip2(b.subspan(4), io::crc32_bzip2(b.first(4))) == 0xFC891918u);
}

TEST_CASE("recording: written, closed, read back through its index, seeked by time", "[io][recording]") {
  const std::string path = write_sample("ts_rec_closed.tsrec", true);
  const io::RecordingReader r(path);
  CHECK_FALSE(r.recovered());
  CHECK(r.lost_bytes() == 0);
  CHECK(r.meta().at("seed") == 7);
  REQUIRE(r.chunks().size() == 5);
  CHECK(r.records() == 50);
  check_records(r, 5);
  CHECK(r.chunks()[2].first_ns == 2'000'000'000);
  CHECK(r.chunks()[2].last_ns == 2'900'000'000);
  CHECK(r.chunk_at(2'500'000'000) == 2);
  CHECK(r.chunk_at(3'000'000'000) == 3);
  CHECK(r.chunk_at(99'000'000'000) == 5);
}

TEST_CASE("recording: a file left without its index (a killed run) is scanned; a cut chunk is lost alone",
          "[io][recording]") {
  const std::string path = write_sample("ts_rec_open.tsrec", false);
  {
    const io::RecordingReader r(path);
    CHECK(r.recovered());
    CHECK(r.lost_bytes() == 0);
    REQUIRE(r.chunks().size() == 5);
    check_records(r, 5);
  }
  // Cut the file in the middle of its last chunk, and then inside a chunk header.
  const io::RecordingReader whole(path);
  const std::uint64_t last = whole.chunks().back().offset;
  const std::uint64_t size = std::filesystem::file_size(path);
  truncate_to(path, last + (size - last) / 2);
  {
    const io::RecordingReader r(path);
    CHECK(r.recovered());
    CHECK(r.chunks().size() == 4);
    CHECK(r.lost_bytes() == (size - last) / 2);
    CHECK_THAT(r.lost_reason(), Catch::Contains("cut off"));
    check_records(r, 4);
  }
  truncate_to(path, last + 10);
  {
    const io::RecordingReader r(path);
    CHECK(r.chunks().size() == 4);
    CHECK(r.lost_bytes() == 10);
  }
}

TEST_CASE("recording: a closed file cut anywhere keeps its complete chunks", "[io][recording]") {
  const std::string path = write_sample("ts_rec_cut.tsrec", true);
  const std::uint64_t size = std::filesystem::file_size(path);
  const io::RecordingReader whole(path);
  const auto& chunks = whole.chunks();
  for (const std::uint64_t cut : {size - 1, size - 17, chunks[3].offset + 40, chunks[1].offset}) {
    const std::string p2 = temp_path("ts_rec_cut2.tsrec");
    std::filesystem::copy_file(path, p2, std::filesystem::copy_options::overwrite_existing);
    truncate_to(p2, cut);
    const io::RecordingReader r(p2);
    CHECK(r.recovered());
    // A chunk is complete when the next one (or, for the last, the index) starts at or before the cut.
    const std::uint64_t index_at = size - 16 - 32 - 28 * chunks.size();
    std::size_t expect = 0;
    for (std::size_t i = 0; i < chunks.size(); ++i) {
      expect += (i + 1 < chunks.size() ? chunks[i + 1].offset : index_at) <= cut ? 1 : 0;
    }
    CHECK(r.chunks().size() == expect);
    CHECK(r.lost_bytes() == cut - (expect < chunks.size() ? chunks[expect].offset : index_at));
    check_records(r, r.chunks().size());
  }
}

TEST_CASE("recording: corrupt data is found, never read as records", "[io][recording]") {
  const std::string path = write_sample("ts_rec_corrupt.tsrec", true);
  const io::RecordingReader whole(path);
  const std::uint64_t at = whole.chunks()[2].offset + 32 + 5;  // inside chunk 2's payload
  {
    std::fstream f(path, std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(static_cast<std::streamoff>(at));
    f.put('\x5a');
  }
  const io::RecordingReader r(path);
  CHECK_FALSE(r.recovered());  // the index is intact
  std::vector<io::Record> recs;
  r.read_chunk(1, recs);
  CHECK(recs.size() == 10);
  CHECK_THROWS_WITH(r.read_chunk(2, recs), Catch::Contains("chunk 2") && Catch::Contains("CRC"));
  // Without the index, the scan stops before the corrupt chunk.
  truncate_to(path, std::filesystem::file_size(path) - 1);
  const io::RecordingReader s(path);
  CHECK(s.recovered());
  CHECK(s.chunks().size() == 2);
  CHECK_THAT(s.lost_reason(), Catch::Contains("CRC"));
}

TEST_CASE("recording: not a recording, another version, a cut header: clear errors", "[io][recording]") {
  const std::string a = temp_path("ts_rec_not.tsrec");
  std::ofstream(a) << "P5\n720 576\n255\n and some more bytes to pass the size check";
  CHECK_THROWS_WITH(io::RecordingReader(a),
                    Catch::Contains("ts_rec_not.tsrec") && Catch::Contains("not a tissue-scan"));
  const std::string b = temp_path("ts_rec_v9.tsrec");
  std::ofstream(b) << "TSREC009" << std::string(40, '\0');
  CHECK_THROWS_WITH(io::RecordingReader(b), Catch::Contains("TSREC009") && Catch::Contains("TSREC001"));
  const std::string c = write_sample("ts_rec_header.tsrec", true);
  truncate_to(c, 20);
  CHECK_THROWS_WITH(io::RecordingReader(c), Catch::Contains("metadata is cut off"));
  CHECK_THROWS_WITH(io::RecordingReader(temp_path("ts_rec_missing.tsrec")), Catch::Contains("cannot open"));
  CHECK_THROWS_AS(io::RecordingWriter("/nonexistent/dir/x.tsrec", nlohmann::json::object()), io::InputError);
  CHECK_THROWS_AS(io::RecordingWriter(temp_path("ts_rec_arr.tsrec"), nlohmann::json::array()), io::InputError);
}

TEST_CASE("scan records: every body round-trips bit-exactly; a cut body names its field", "[io][recording]") {
  std::mt19937 rng(3);
  cv::Mat left(57, 71, CV_8UC3), right(57, 71, CV_8UC3), us(40, 33, CV_8UC1);
  cv::randu(left, 0, 256);
  cv::randu(right, 0, 256);
  cv::randu(us, 0, 256);
  Pose p = Pose::Identity();
  p.linear() = Eigen::AngleAxisd(0.3, Vec3(1, 2, 3).normalized()).toRotationMatrix();
  p.translation() = Vec3(0.0123456789, -0.05, 0.0666);
  const io::StereoRecord s{42, 1'600'000'000, true, left, right};
  const auto sb = io::encode(s);
  const auto s2 = io::decode_stereo(sb, "x");
  CHECK(s2.sequence == 42);
  CHECK(s2.capture_ns == 1'600'000'000);
  CHECK(cv::norm(s2.left, left, cv::NORM_INF) == 0.0);
  CHECK(cv::norm(s2.right, right, cv::NORM_INF) == 0.0);
  const auto u2 = io::decode_ultrasound(io::encode(io::UltrasoundRecord{9, 5, true, us}), "x");
  CHECK((u2.in_contact && u2.sequence == 9 && cv::norm(u2.image, us, cv::NORM_INF) == 0.0));
  io::ArmRecord a;
  a.state = 5;
  a.measured_jp = {0.1, -0.2, 0.13, 0.4, 0.5, -0.6};
  a.measured_cp = p;
  a.goal = p.inverse();
  a.effort = {1, 2, 3, 4, 5, 6, 7};
  const auto a2 = io::decode_arm(io::encode(a), "x");
  CHECK(a2.measured_jp == a.measured_jp);
  CHECK(a2.measured_cp.matrix() == p.matrix());
  CHECK(a2.goal.matrix() == a.goal.matrix());
  CHECK(a2.effort == a.effort);
  io::TissueRecord t{7, 1, true, p, 20, 3, 2, 150, 1.5e-4, "degraded: few inliers"};
  const auto t2 = io::decode_tissue(io::encode(t), "x");
  CHECK((t2.T_now_init.matrix() == p.matrix() && t2.reason == t.reason && t2.inliers == 150));
  io::MarkerRecord m{8, 320'000'000, true, p, 0.21, 21, ""};
  const auto m2 = io::decode_marker(io::encode(m), "x");
  CHECK((m2.C_T_M.matrix() == p.matrix() && m2.rms_px == 0.21 && m2.circles_used == 21));
  CHECK(io::decode_pose(io::encode_pose(p), "x").matrix() == p.matrix());
  CHECK(io::decode_text(io::encode_text("contact at 3.2 s"), "x") == "contact at 3.2 s");

  auto cut = io::encode(t);
  cut.resize(cut.size() - 3);
  CHECK_THROWS_WITH(io::decode_tissue(cut, "rec.tsrec chunk 3"),
                    Catch::Contains("rec.tsrec chunk 3") && Catch::Contains("reason"));
  auto longer = io::encode(m);
  longer.push_back(0);
  CHECK_THROWS_WITH(io::decode_marker(longer, "f"), Catch::Contains("1 bytes after"));
  auto bad_png = sb;
  bad_png[30] ^= 0xFF;  // inside the left PNG's signature/header
  CHECK_THROWS_WITH(io::decode_stereo(bad_png, "f"), Catch::Contains("left image"));
}

TEST_CASE("scan recorder: records land in order from its worker; the file replays", "[io][recording]") {
  const std::string path = temp_path("ts_scan_recorder.tsrec");
  cv::Mat img(48, 64, CV_8UC3);
  cv::randu(img, 0, 256);
  const int first = img.at<cv::Vec3b>(0, 0)[0];
  {
    io::ScanRecorder rec(path, {{"kind", "test"}}, 2);
    for (int i = 0; i < 12; ++i) {
      const std::int64_t t = std::int64_t{i} * 40'000'000;
      REQUIRE(rec.stereo(t, {static_cast<std::uint64_t>(i), t, true, img, img}));
      REQUIRE(rec.event(t, "event " + std::to_string(i)));
      img.at<cv::Vec3b>(0, 0)[0] = static_cast<std::uint8_t>(i);
    }
    REQUIRE(rec.close());
    CHECK(rec.records() == 24);
  }
  const io::RecordingReader r(path);
  std::vector<io::Record> recs;
  int n = 0;
  for (std::size_t c = 0; c < r.chunks().size(); ++c) {
    r.read_chunk(c, recs);
    for (const auto& x : recs) {
      const int i = n / 2;
      if (n % 2 == 0) {
        REQUIRE(x.type == static_cast<std::uint16_t>(io::ScanRecordType::stereo));
        const auto s = io::decode_stereo(x.bytes, "t");
        CHECK(s.sequence == static_cast<std::uint64_t>(i));
        CHECK(s.left.at<cv::Vec3b>(0, 0)[0] == (i == 0 ? first : i - 1));
      } else {
        CHECK(io::decode_text(x.bytes, "t") == "event " + std::to_string(i));
      }
      ++n;
    }
  }
  CHECK(n == 24);
}

TEST_CASE("record cursor: records of one type across chunks, from a chunk on, rewound", "[io][recording]") {
  const std::string path = write_sample("ts_rec_cursor.tsrec", true);
  const io::RecordingReader r(path);
  io::RecordCursor c(r);
  int n = 0;
  while (const io::Record* rec = c.next(3)) {
    CHECK(rec->type == 3);
    CHECK(rec->t_ns == std::int64_t{3 + 5 * n} * 100'000'000);
    CHECK(c.chunk() == static_cast<std::size_t>((3 + 5 * n) / 10));
    ++n;
  }
  CHECK(n == 10);
  CHECK(c.next() == nullptr);
  c.rewind(r.chunk_at(4'000'000'000));
  const io::Record* first = c.next();
  REQUIRE(first != nullptr);
  CHECK(first->t_ns == 4'000'000'000);
}

TEST_CASE("recorded camera: written and read back; a missing or unusable field named", "[io][recording]") {
  io::RecordedCamera c{720, 576, 25.0, {630.5f, 360.25f, 288.75f, 0.00414f, 0.0f}};
  const nlohmann::json meta = {{"camera", io::camera_meta(c)}};
  const io::RecordedCamera r = io::recorded_camera(meta, "run.tsrec");
  CHECK((r.width_px == 720 && r.height_px == 576 && r.rate_hz == 25.0));
  CHECK(
      (r.camera.f_px == 630.5f && r.camera.cx == 360.25f && r.camera.cy == 288.75f && r.camera.baseline_m == 0.00414f));
  nlohmann::json no_f = meta;
  no_f["camera"].erase("f_px");
  CHECK_THROWS_WITH(io::recorded_camera(no_f, "run.tsrec"),
                    Catch::Contains("run.tsrec") && Catch::Contains("camera.f_px"));
  nlohmann::json tiny = meta;
  tiny["camera"]["width_px"] = 4;
  CHECK_THROWS_WITH(io::recorded_camera(tiny, "run.tsrec"), Catch::Contains("not a camera this pipeline can run"));
  CHECK_THROWS_WITH(io::recorded_camera(nlohmann::json::object(), "run.tsrec"), Catch::Contains("no camera object"));
}
