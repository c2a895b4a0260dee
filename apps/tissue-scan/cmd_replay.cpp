// `tissue-scan replay FILE [--json]`: runs the scan's vision pipeline (VisionPipeline: ELAS, the
// cloud, the tissue tracker, the marker tracker) again on a recording's stereo pairs, in the order
// the scan ran it (the reference frame, every delivered pair for the marker with the priors the
// scan gave it, the tissue loop's pairs), and compares every estimate with the recorded one. On
// the build that recorded it the estimates are bit-identical (max_pose_difference_mm = 0).
// A recording without its index (a killed run) replays up to its last complete chunk.
#include <unistd.h>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>

#include "cli.hpp"
#include "ts/io/errors.hpp"
#include "ts/io/recording.hpp"
#include "ts/io/scan_record.hpp"
#include "ts/kernels/dispatch.hpp"
#include "vision_pipeline.hpp"

namespace ts::app {
namespace {

struct ReplayOptions {
  std::string file;
  bool json = false;
};

struct Difference {
  double max_mm = 0.0, max_deg = 0.0;
  long long compared = 0, mismatches = 0;
  std::string first_mismatch;

  void pose(const Pose& a, const Pose& b) {
    max_mm = std::max(max_mm, 1e3 * (a.translation() - b.translation()).norm());
    const double c = std::clamp(0.5 * ((a.linear().transpose() * b.linear()).trace() - 1.0), -1.0, 1.0);
    // Exactly equal rotations give 0 (acos(1)); anything else its angle.
    max_deg = std::max(max_deg, a.linear() == b.linear() ? 0.0 : std::acos(c) * 180.0 / kPi);
  }
  void mismatch(const std::string& what) {
    ++mismatches;
    if (first_mismatch.empty()) first_mismatch = what;
  }
};

int run_replay(const ReplayOptions& o) {
  const auto wall0 = std::chrono::steady_clock::now();
  const io::RecordingReader reader(o.file);
  const nlohmann::json& meta = reader.meta();
  if (meta.value("kind", "") != "tissue-scan scan") {
    throw io::InputError("replay: '" + o.file + "' is a recording of '" + meta.value("kind", "?") +
                         "', not of a scan: replay reruns a scan's vision pipeline");
  }
  const io::RecordedCamera rc = io::recorded_camera(meta, o.file);
  const kernels::RectifiedCamera& cam = rc.camera;
  const int w = rc.width_px, h = rc.height_px;
  const std::string built_by = meta.value("build", "?");
  const bool same_build = built_by == version_line() && meta.value("cpu_target", "") == kernels::active_target();
  std::fprintf(stderr, "replay: %s: %zu chunks, %llu records, %dx%d, recorded by %s on %s\n", o.file.c_str(),
               reader.chunks().size(), static_cast<unsigned long long>(reader.records()), w, h, built_by.c_str(),
               meta.value("cpu_target", "?").c_str());
  if (!same_build) {
    std::fprintf(stderr,
                 "replay: this is %s on %s: another build or SIMD target may give (slightly) different estimates\n",
                 version_line().c_str(), kernels::active_target().c_str());
  }
  if (reader.recovered()) {
    std::fprintf(stderr, "replay: the recording has no index (the run did not close it): %zu complete chunks%s%s\n",
                 reader.chunks().size(), reader.lost_bytes() > 0 ? "; lost after them: " : "",
                 reader.lost_bytes() > 0
                     ? (std::to_string(reader.lost_bytes()) + " bytes, " + reader.lost_reason()).c_str()
                     : "");
  }

  // The recording's ELAS preset (recordings from before it was recorded: robotics, the scan's then).
  std::string preset = "robotics";
  if (meta.contains("vision") && meta["vision"].is_object()) preset = meta["vision"].value("elas_preset", preset);
  if (preset != "robotics" && preset != "middlebury") {
    throw io::InputError("replay: '" + o.file + "': metadata field 'vision.elas_preset' is '" + preset +
                         "', expected robotics or middlebury");
  }
  VisionPipeline vision(cam, w, h, preset);
  std::map<std::uint64_t, io::StereoRecord> pairs;  // the newest few, by sequence
  Difference tissue_diff, marker_diff;
  long long frames = 0, ultrasound = 0, arm = 0, events = 0, tissue_n = 0, marker_n = 0, unknown = 0;
  std::string last_event;
  const bool tty = isatty(STDERR_FILENO) != 0;
  std::vector<io::Record> recs;
  auto pair_of = [&](std::uint64_t seq, const std::string& where) -> const io::StereoRecord& {
    const auto it = pairs.find(seq);
    if (it == pairs.end()) {
      throw io::InputError("replay: " + where + ": an estimate of stereo pair " + std::to_string(seq) +
                           ", which is not in the recording before it (a corrupt recording)");
    }
    return it->second;
  };
  for (std::size_t ci = 0; ci < reader.chunks().size(); ++ci) {
    reader.read_chunk(ci, recs);
    for (std::size_t ri = 0; ri < recs.size(); ++ri) {
      const io::Record& r = recs[ri];
      const std::string where = "'" + o.file + "' chunk " + std::to_string(ci) + " record " + std::to_string(ri);
      switch (static_cast<io::ScanRecordType>(r.type)) {
        case io::ScanRecordType::stereo: {
          io::StereoRecord s = io::decode_stereo(r.bytes, where);
          if (s.left.cols != w || s.left.rows != h) {
            throw io::InputError("replay: " + where + ": a " + std::to_string(s.left.cols) + "x" +
                                 std::to_string(s.left.rows) + " pair in a recording of a " + std::to_string(w) + "x" +
                                 std::to_string(h) + " camera");
          }
          ++frames;
          const std::uint64_t seq = s.sequence;
          pairs[seq] = std::move(s);
          while (pairs.size() > 8) pairs.erase(pairs.begin());
          break;
        }
        case io::ScanRecordType::tissue_init:
        case io::ScanRecordType::tissue_estimate: {
          const io::TissueRecord t = io::decode_tissue(r.bytes, where);
          const io::StereoRecord& p = pair_of(t.sequence, where);
          const bool init = r.type == static_cast<std::uint16_t>(io::ScanRecordType::tissue_init);
          vision.reconstruct(p.left, p.right, init);
          const control::TissueEstimate e = init ? vision.init_tissue(p.left) : vision.update_tissue(p.left);
          ++tissue_n;
          ++tissue_diff.compared;
          if (e.T_now_init.has_value() != t.has_pose || static_cast<std::uint8_t>(e.state) != t.state) {
            tissue_diff.mismatch("tissue estimate of pair " + std::to_string(t.sequence) + ": recorded " +
                                 (t.has_pose ? "a pose" : "no pose (" + t.reason + ")") + ", replayed " +
                                 (e.T_now_init ? "a pose" : "no pose (" + e.reason + ")"));
          } else if (e.T_now_init) {
            tissue_diff.pose(*e.T_now_init, t.T_now_init);
          }
          break;
        }
        case io::ScanRecordType::marker_predict:
          vision.predict_marker(io::decode_pose(r.bytes, where));
          break;
        case io::ScanRecordType::marker_estimate: {
          const io::MarkerRecord m = io::decode_marker(r.bytes, where);
          const io::StereoRecord& p = pair_of(m.sequence, where);
          const control::MarkerEstimate e = vision.update_marker(p.left, m.capture_ns);
          ++marker_n;
          ++marker_diff.compared;
          if (e.found != m.found) {
            marker_diff.mismatch("marker in pair " + std::to_string(m.sequence) + ": recorded " +
                                 (m.found ? "found" : "lost (" + m.reason + ")") + ", replayed " +
                                 (e.found ? "found" : "lost (" + e.reason + ")"));
          } else if (e.found) {
            marker_diff.pose(e.C_T_M, m.C_T_M);
          }
          break;
        }
        case io::ScanRecordType::ultrasound:
          (void)io::decode_ultrasound(r.bytes, where);
          ++ultrasound;
          break;
        case io::ScanRecordType::arm:
          (void)io::decode_arm(r.bytes, where);
          ++arm;
          break;
        case io::ScanRecordType::event:
          last_event = io::decode_text(r.bytes, where);
          ++events;
          break;
        default:
          ++unknown;
          break;
      }
    }
    if (tty) {
      std::fprintf(stderr, "\rreplay: chunk %zu/%zu, %lld pairs", ci + 1, reader.chunks().size(), frames);
    } else if ((ci + 1) % 10 == 0) {
      std::fprintf(stderr, "replay: chunk %zu/%zu, %lld pairs\n", ci + 1, reader.chunks().size(), frames);
    }
  }
  if (tty) std::fputc('\n', stderr);
  const long long mismatches = tissue_diff.mismatches + marker_diff.mismatches;
  const double max_mm = std::max(tissue_diff.max_mm, marker_diff.max_mm);
  const double max_deg = std::max(tissue_diff.max_deg, marker_diff.max_deg);
  const bool identical = mismatches == 0 && max_mm == 0.0 && max_deg == 0.0;
  const double wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
  const std::string first =
      !tissue_diff.first_mismatch.empty() ? tissue_diff.first_mismatch : marker_diff.first_mismatch;
  const nlohmann::json j = {{"file", o.file},
                            {"frames", frames},
                            {"tissue_estimates", tissue_n},
                            {"marker_estimates", marker_n},
                            {"ultrasound_frames", ultrasound},
                            {"arm_samples", arm},
                            {"events", events},
                            {"unknown_records", unknown},
                            {"chunks", reader.chunks().size()},
                            {"recovered", reader.recovered()},
                            {"lost_bytes", reader.lost_bytes()},
                            {"max_pose_difference_mm", max_mm},
                            {"max_rotation_difference_deg", max_deg},
                            {"tissue_max_difference_mm", tissue_diff.max_mm},
                            {"marker_max_difference_mm", marker_diff.max_mm},
                            {"mismatches", mismatches},
                            {"first_mismatch", first.empty() ? nlohmann::json(nullptr) : nlohmann::json(first)},
                            {"identical", identical},
                            {"same_build", same_build},
                            {"recorded_by", built_by},
                            {"last_event", last_event},
                            {"wall_seconds", wall_s}};
  if (o.json) {
    std::printf("%s\n", j.dump().c_str());
  } else {
    std::printf("tissue-scan replay: %s\n", o.file.c_str());
    std::printf(
        "  %lld stereo pairs, %lld tissue and %lld marker estimates rerun; %lld ultrasound frames, %lld arm "
        "samples, %lld events\n",
        frames, tissue_n, marker_n, ultrasound, arm, events);
    std::printf("  max pose difference %.3g mm, %.3g deg (tissue %.3g mm, marker %.3g mm); mismatches %lld\n", max_mm,
                max_deg, tissue_diff.max_mm, marker_diff.max_mm, mismatches);
    std::printf("  estimates %s the recorded ones%s%s\n", identical ? "are bit-identical to" : "differ from",
                first.empty() ? "" : "; first: ", first.c_str());
    if (reader.recovered())
      std::printf("  recording without index: replayed its %zu complete chunks\n", reader.chunks().size());
    std::printf("  last event: %s; %.1f s wall\n", last_event.empty() ? "(none)" : last_event.c_str(), wall_s);
  }
  std::fflush(stdout);
  if (!identical) {
    std::fprintf(stderr, "replay: the estimates differ from the recorded ones (%lld mismatches, %.3g mm)%s\n",
                 mismatches, max_mm, same_build ? "" : ": recorded by another build");
    return kExitFailure;
  }
  return kExitOk;
}

}  // namespace

Subcommand replay_subcommand() {
  return {"replay", "Rerun the vision pipeline on a scan's recording and compare with the recorded estimates",
          [](CLI::App& sub) -> Action {
            auto o = std::make_shared<ReplayOptions>();
            sub.add_option("FILE", o->file, "A recording from `tissue-scan scan --record FILE`")
                ->required()
                ->check(CLI::ExistingFile);
            sub.add_flag("--json", o->json, "Print one JSON object on stdout");
            return [o] { return run_replay(*o); };
          }};
}

}  // namespace ts::app
