// `tissue-scan eval`: the paper's evaluation (Sec. IV) on the bench world. One scan per distinct
// condition, run as child processes of this executable (`tissue-scan scan ... --task hold`), as many
// at once as --jobs; the tables printed beside the paper's, row by row:
//   Table II (visual servoing): free-form, then profiles 1-3 along x, y, z (ten trials);
//   Table III (tissue tracking): in-hand rotation, then profiles 1-3 along x, y, z and "free-form"
//            (the profile on all three axes at once, --axis xyz) (thirteen trials);
//   Fig. 5 (ultrasound stability): NCC while holding one point, motion compensation on and off, on
//            profile 3 along x, y and z.
// The profile 1-3 runs along x, y, z serve both tables (and, for profile 3, the NCC with
// compensation on): 17 scans in all. Every scan holds one plan point (the NCC needs it; the errors
// of the tables are defined for any task).
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "cli.hpp"
#include "ts/core/rates.hpp"
#include "ts/hal/mock/scene.hpp"
#include "ts/io/csv.hpp"
#include "ts/io/errors.hpp"
#include "ts/io/process.hpp"
#include "ts/io/report.hpp"

namespace ts::app {
namespace {

std::atomic<bool> g_eval_interrupted{false};
extern "C" void on_eval_signal(int /*sig*/) { g_eval_interrupted.store(true); }

struct EvalOptions {
  std::uint64_t seed = 1;
  double seconds = 30.0;
  int jobs = 0;  ///< 0: the machine's cores
  std::string json;
  std::string report;
  std::string texture;  ///< scan --texture for every trial ("": the scan's default)
  /// scan --probe-latency-ms / --tissue-latency-ms for every trial (the rates table's by default).
  double probe_latency_ms = 1e-6 * static_cast<double>(rates::kProbe.latency_ns);
  double tissue_latency_ms = 1e-6 * static_cast<double>(rates::kTissue.latency_ns);
};

struct MeanStd {
  double mean = std::nan(""), std = std::nan("");
};

struct Trial {
  std::string name;    ///< e.g. "profile1-x", "free-form", "profile3-z-nomc"
  std::string motion;  ///< scan --motion
  std::string axis;    ///< scan --axis
  bool no_mc = false;
  // Results.
  int exit_code = -1;
  double wall_s = 0.0;
  std::string stop_reason;
  MeanStd trk_mm, trk_deg, vs_mm, vs_deg;
  double ncc = std::nan("");
  std::vector<double> ncc_t, ncc_v;  ///< the NCC series (from the trial's report)
};

/// A paper row: Table II or III label, the trial it is compared with, the paper's figures.
struct PaperRow {
  const char* group;
  const char* label;
  const char* trial;
  double mm, mm_std, deg, deg_std;  ///< NaN where the paper gives none
};

constexpr double kNone = std::numeric_limits<double>::quiet_NaN();

// Table II of the paper (visual servoing error, mean +- std).
const PaperRow kTable2[] = {
    {"Free-form", "", "free-form", 1.796, 0.728, 1.018, 0.604},
    {"Profile 1", "x", "profile1-x", 0.683, 0.222, 0.505, 0.212},
    {"Profile 1", "y", "profile1-y", 0.696, 0.348, 0.578, 0.176},
    {"Profile 1", "z", "profile1-z", 0.662, 0.308, 0.376, 0.171},
    {"Profile 2", "x", "profile2-x", 0.567, 0.166, 0.513, 0.217},
    {"Profile 2", "y", "profile2-y", 0.544, 0.248, 0.552, 0.195},
    {"Profile 2", "z", "profile2-z", 0.519, 0.222, 0.383, 0.192},
    {"Profile 3", "x", "profile3-x", 0.752, 0.219, 0.874, 0.377},
    {"Profile 3", "y", "profile3-y", 0.624, 0.290, 0.828, 0.325},
    {"Profile 3", "z", "profile3-z", 0.699, 0.267, 0.570, 0.210},
};
const PaperRow kTable2Total{"Total", "", "", 0.754, 0.302, 0.620, 0.268};

// Table III of the paper (tissue tracking error, mean +- std).
const PaperRow kTable3[] = {
    {"In-hand rotation", "", "in-hand", kNone, kNone, 2.120, 1.880},
    {"Profile 1", "x", "profile1-x", 0.691, 0.437, 1.172, 0.589},
    {"Profile 1", "y", "profile1-y", 0.678, 0.437, 0.989, 0.464},
    {"Profile 1", "z", "profile1-z", 0.580, 0.261, 0.915, 0.452},
    {"Profile 1", "free-form", "profile1-xyz", 0.521, 0.214, 1.504, 0.769},
    {"Profile 2", "x", "profile2-x", 0.854, 0.375, 1.183, 0.506},
    {"Profile 2", "y", "profile2-y", 0.966, 0.392, 1.597, 0.669},
    {"Profile 2", "z", "profile2-z", 0.878, 0.308, 2.160, 0.845},
    {"Profile 2", "free-form", "profile2-xyz", 0.647, 0.336, 0.997, 0.497},
    {"Profile 3", "x", "profile3-x", 0.706, 0.352, 1.134, 0.645},
    {"Profile 3", "y", "profile3-y", 0.573, 0.255, 1.229, 0.613},
    {"Profile 3", "z", "profile3-z", 0.696, 0.291, 1.600, 0.694},
    {"Profile 3", "free-form", "profile3-xyz", 0.739, 0.312, 1.376, 0.615},
};
const PaperRow kTable3Total{"Total", "", "", 0.711, 0.315, 1.383, 0.711};

Trial make_trial(std::string name, std::string motion, std::string axis, bool no_mc = false) {
  Trial t;
  t.name = std::move(name);
  t.motion = std::move(motion);
  t.axis = std::move(axis);
  t.no_mc = no_mc;
  return t;
}

std::vector<Trial> trial_matrix() {
  std::vector<Trial> t;
  t.push_back(make_trial("free-form", "free-form", "x"));
  t.push_back(make_trial("in-hand", "in-hand", "x"));
  for (const char* p : {"profile1", "profile2", "profile3"}) {
    for (const char* a : {"x", "y", "z", "xyz"}) {
      t.push_back(make_trial(std::string(p) + "-" + a, p, a));
    }
  }
  for (const char* a : {"x", "y", "z"}) {
    t.push_back(make_trial(std::string("profile3-") + a + "-nomc", "profile3", a, true));
  }
  return t;
}

const Trial* find(const std::vector<Trial>& trials, const std::string& name) {
  for (const Trial& t : trials) {
    if (t.name == name) return &t;
  }
  return nullptr;
}

MeanStd mean_std_of(const nlohmann::json& j) {
  MeanStd m;
  if (j.is_object() && j.contains("mean") && j["mean"].is_number()) m.mean = j["mean"].get<double>();
  if (j.is_object() && j.contains("std") && j["std"].is_number()) m.std = j["std"].get<double>();
  return m;
}

void read_results(Trial& t, const std::filesystem::path& dir) {
  std::ifstream f(dir / "scan.json");
  if (!f) return;
  nlohmann::json j;
  try {
    f >> j;
  } catch (const nlohmann::json::exception&) {
    return;
  }
  auto at = [&](const char* a, const char* b) {
    return j.contains(a) && j[a].contains(b) ? mean_std_of(j[a][b]) : MeanStd{};
  };
  t.trk_mm = at("tracking", "translation_error_mm");
  t.trk_deg = at("tracking", "rotation_error_deg");
  t.vs_mm = at("servoing", "translation_error_mm");
  t.vs_deg = at("servoing", "rotation_error_deg");
  if (j.contains("ultrasound") && j["ultrasound"].contains("ncc_mean") && j["ultrasound"]["ncc_mean"].is_number())
    t.ncc = j["ultrasound"]["ncc_mean"].get<double>();
  if (j.contains("stop_reason") && j["stop_reason"].is_string()) t.stop_reason = j["stop_reason"].get<std::string>();
  if (std::filesystem::exists(dir / "servoing.csv")) {
    const io::CsvTable csv = io::read_csv((dir / "servoing.csv").string());
    const std::size_t ct = csv.column("t_s"), cn = csv.column("ncc");
    for (std::size_t r = 0; r < csv.rows.size(); ++r) {
      if (csv.rows[r][cn].empty()) continue;
      t.ncc_t.push_back(csv.number(r, ct));
      t.ncc_v.push_back(csv.number(r, cn));
    }
  }
}

/// Trials pooled with equal weight (each runs the same time): the mean of the means and the
/// standard deviation of all their samples taken together.
MeanStd pooled(const std::vector<MeanStd>& v) {
  double m = 0.0, s2 = 0.0;
  int n = 0;
  for (const MeanStd& x : v) {
    if (!std::isfinite(x.mean) || !std::isfinite(x.std)) continue;
    m += x.mean;
    s2 += x.std * x.std + x.mean * x.mean;
    ++n;
  }
  if (n == 0) return {};
  m /= n;
  return {m, std::sqrt(std::max(0.0, s2 / n - m * m))};
}

std::string pm(double m, double s) {
  if (!std::isfinite(m)) return "-";
  char b[48];
  std::snprintf(b, sizeof b, "%.3f +- %.3f", m, std::isfinite(s) ? s : 0.0);
  return b;
}

struct TableOut {
  io::ReportTable table;
  nlohmann::json json = nlohmann::json::array();
};

/// Prints one of the paper's tables with ours beside it; `tracking` picks the measure.
TableOut print_table(const char* title, const PaperRow* rows, std::size_t n, const PaperRow& total,
                     const std::vector<Trial>& trials, bool tracking) {
  TableOut out;
  out.table.title = title;
  out.table.header = {"deformation", "ours mm", "paper mm", "ours deg", "paper deg"};
  std::printf("\n%s\n  %-28s %18s %18s   %18s %18s\n", title, "deformation", "ours mm", "paper mm", "ours deg",
              "paper deg");
  std::vector<MeanStd> all_mm, all_deg;
  for (std::size_t i = 0; i < n; ++i) {
    const PaperRow& r = rows[i];
    const Trial* t = find(trials, r.trial);
    const MeanStd mm = t ? (tracking ? t->trk_mm : t->vs_mm) : MeanStd{};
    const MeanStd deg = t ? (tracking ? t->trk_deg : t->vs_deg) : MeanStd{};
    const bool show_mm = std::isfinite(r.mm);  // the in-hand row has rotation only
    if (show_mm) all_mm.push_back(mm);
    all_deg.push_back(deg);
    const std::string label = std::string(r.group) + (r.label[0] ? std::string(" ") + r.label : "");
    const std::string ours_mm = show_mm ? pm(mm.mean, mm.std) : "-";
    std::printf("  %-28s %18s %18s   %18s %18s%s\n", label.c_str(), ours_mm.c_str(), pm(r.mm, r.mm_std).c_str(),
                pm(deg.mean, deg.std).c_str(), pm(r.deg, r.deg_std).c_str(),
                t && t->exit_code != 0 ? "   (trial failed)" : "");
    out.table.rows.push_back({label, ours_mm, pm(r.mm, r.mm_std), pm(deg.mean, deg.std), pm(r.deg, r.deg_std)});
    out.json.push_back({{"deformation", label},
                        {"trial", r.trial},
                        {"ours",
                         {{"translation_mm", {{"mean", mm.mean}, {"std", mm.std}}},
                          {"rotation_deg", {{"mean", deg.mean}, {"std", deg.std}}}}},
                        {"paper",
                         {{"translation_mm", {{"mean", r.mm}, {"std", r.mm_std}}},
                          {"rotation_deg", {{"mean", r.deg}, {"std", r.deg_std}}}}}});
  }
  const MeanStd tm = pooled(all_mm), td = pooled(all_deg);
  std::printf("  %-28s %18s %18s   %18s %18s\n", "Total", pm(tm.mean, tm.std).c_str(),
              pm(total.mm, total.mm_std).c_str(), pm(td.mean, td.std).c_str(), pm(total.deg, total.deg_std).c_str());
  out.table.rows.push_back(
      {"Total", pm(tm.mean, tm.std), pm(total.mm, total.mm_std), pm(td.mean, td.std), pm(total.deg, total.deg_std)});
  out.json.push_back({{"deformation", "Total"},
                      {"ours",
                       {{"translation_mm", {{"mean", tm.mean}, {"std", tm.std}}},
                        {"rotation_deg", {{"mean", td.mean}, {"std", td.std}}}}},
                      {"paper",
                       {{"translation_mm", {{"mean", total.mm}, {"std", total.mm_std}}},
                        {"rotation_deg", {{"mean", total.deg}, {"std", total.deg_std}}}}}});
  return out;
}

nlohmann::json num_or_null(double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr); }

int run_eval(const EvalOptions& o) {
  std::vector<Trial> trials = trial_matrix();
  if (!o.texture.empty()) {
    // Refused here, before 17 scans each refuse it (the message names the file).
    try {
      (void)hal::mock::load_texture(o.texture);
    } catch (const io::InputError& e) {
      throw io::InputError(std::string("eval: --texture: ") + e.what());
    }
  }
  const int jobs = o.jobs > 0 ? o.jobs : std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
  // Where the trials write: the report's trials/ directory, or a temporary one.
  std::filesystem::path base;
  bool temporary = false;
  if (!o.report.empty()) {
    ensure_output_dir(o.report);
    base = std::filesystem::path(o.report) / "trials";
  } else {
    base = std::filesystem::temp_directory_path() / ("tissue-scan-eval-" + std::to_string(getpid()));
    temporary = true;
  }
  std::error_code ec;
  std::filesystem::create_directories(base, ec);
  if (ec) throw io::InputError("eval: cannot create '" + base.string() + "': " + ec.message());
  std::fprintf(stderr,
               "eval: %zu scans of %.0f s (seed %llu, delivery latency probe %g ms, tissue %g ms), %d at a time; trial "
               "logs in %s\n",
               trials.size(), o.seconds, static_cast<unsigned long long>(o.seed), o.probe_latency_ms,
               o.tissue_latency_ms, jobs, base.c_str());
  const auto wall0 = std::chrono::steady_clock::now();
  std::atomic<std::size_t> next{0};
  std::atomic<int> done{0};
  std::mutex print;
  auto worker = [&] {
    for (std::size_t i; !g_eval_interrupted.load() && (i = next.fetch_add(1)) < trials.size();) {
      Trial& t = trials[i];
      const std::filesystem::path dir = base / t.name;
      std::filesystem::create_directories(dir, ec);
      std::vector<std::string> args{"tissue-scan", "scan",
                                    "--motion",    t.motion,
                                    "--axis",      t.axis,
                                    "--seed",      std::to_string(o.seed),
                                    "--seconds",   std::to_string(o.seconds),
                                    "--task",      "hold",
                                    "--report",    dir.string()};
      if (t.no_mc) args.push_back("--no-mc");
      for (const auto& [flag, ms] : {std::pair{"--probe-latency-ms", o.probe_latency_ms},
                                     std::pair{"--tissue-latency-ms", o.tissue_latency_ms}}) {
        char text[32];
        std::snprintf(text, sizeof text, "%.17g", ms);
        args.emplace_back(flag);
        args.emplace_back(text);
      }
      if (!o.texture.empty()) {
        args.push_back("--texture");
        args.push_back(o.texture);
      }
      const auto a = std::chrono::steady_clock::now();
      t.exit_code = io::run_process(io::self_executable(), args, (dir / "scan.log").string());
      t.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - a).count();
      read_results(t, dir);
      const int k = ++done;
      std::lock_guard<std::mutex> lock(print);
      std::fprintf(stderr, "eval: [%2d/%zu] %-16s %s in %.0f s%s%s\n", k, trials.size(), t.name.c_str(),
                   t.exit_code == 0 ? "done" : "FAILED", t.wall_s, t.exit_code == 0 ? "" : ": ",
                   t.exit_code == 0 ? "" : (t.stop_reason.empty() ? "see scan.log" : t.stop_reason.c_str()));
    }
  };
  // Ctrl-C: the running scans get it too (they retreat and write their results); no new trial
  // starts, and the tables are printed for what ran.
  g_eval_interrupted.store(false);
  std::signal(SIGINT, on_eval_signal);
  std::signal(SIGTERM, on_eval_signal);
  std::vector<std::thread> pool;
  pool.reserve(static_cast<std::size_t>(jobs));
  for (int j = 0; j < jobs; ++j) pool.emplace_back(worker);
  for (auto& th : pool) th.join();
  std::signal(SIGINT, SIG_DFL);
  std::signal(SIGTERM, SIG_DFL);
  const bool interrupted = g_eval_interrupted.load();
  if (interrupted) std::fprintf(stderr, "eval: interrupted: the tables below hold the trials that ran\n");
  const double wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();

  std::printf(
      "tissue-scan eval: the paper's trials on the bench world, %.0f s each, seed %llu (ours beside the "
      "paper's, mean +- std)\n",
      o.seconds, static_cast<unsigned long long>(o.seed));
  const TableOut t2 =
      print_table("Table II: visual servoing error", kTable2, std::size(kTable2), kTable2Total, trials, false);
  const TableOut t3 =
      print_table("Table III: tissue tracking error", kTable3, std::size(kTable3), kTable3Total, trials, true);
  // Fig. 5: NCC with motion compensation on and off, profile 3 along x, y, z.
  std::printf(
      "\nFig. 5: ultrasound NCC while holding one point, profile 3 (paper: compensation on is "
      "significantly higher)\n  %-10s %10s %10s %10s\n",
      "axis", "MC on", "MC off", "on - off");
  io::ReportTable t5{"Fig. 5: ultrasound NCC while holding, profile 3", {"axis", "MC on", "MC off", "on - off"}, {}};
  nlohmann::json ncc_json = nlohmann::json::array();
  io::PlotSpec fig{"Ultrasound NCC with the first in-contact frame, profile 3 (MC on: solid colours, off: grey)",
                   "time (s)",
                   "NCC",
                   {},
                   {},
                   "",
                   0.0,
                   1.0};
  const cv::Scalar colours[] = {cv::Scalar(200, 90, 20), cv::Scalar(20, 130, 240), cv::Scalar(40, 160, 40)};
  int c = 0;
  for (const char* a : {"x", "y", "z"}) {
    const Trial* on = find(trials, std::string("profile3-") + a);
    const Trial* off = find(trials, std::string("profile3-") + a + "-nomc");
    const double von = on ? on->ncc : kNone, voff = off ? off->ncc : kNone;
    char b[3][16];
    std::snprintf(b[0], 16, "%.3f", von);
    std::snprintf(b[1], 16, "%.3f", voff);
    std::snprintf(b[2], 16, "%+.3f", von - voff);
    std::printf("  %-10s %10s %10s %10s\n", a, b[0], b[1], b[2]);
    t5.rows.push_back({a, b[0], b[1], b[2]});
    ncc_json.push_back({{"axis", a}, {"mc_on", num_or_null(von)}, {"mc_off", num_or_null(voff)}});
    if (on) fig.series.push_back({std::string(a) + " on", colours[c], on->ncc_t, on->ncc_v});
    if (off) {
      const double g = 110 + 40 * c;
      fig.series.push_back({std::string(a) + " off", cv::Scalar(g, g, g), off->ncc_t, off->ncc_v});
    }
    ++c;
  }
  int failed = 0;
  for (const Trial& t : trials) failed += t.exit_code != 0 ? 1 : 0;  // not run (-1) counts too
  const auto ran = std::count_if(trials.begin(), trials.end(), [](const Trial& t) { return t.exit_code >= 0; });
  std::printf("\n  %lld of %zu scans ran in %.0f s wall (%d at a time)%s\n", static_cast<long long>(ran), trials.size(),
              wall_s, jobs, failed ? "; the others failed or did not run (see their scan.log)" : "");
  std::fflush(stdout);

  nlohmann::json result = {{"seed", o.seed},
                           {"seconds", o.seconds},
                           {"texture", o.texture.empty() ? hal::mock::default_texture_path() : o.texture},
                           {"jobs", jobs},
                           {"delivery_latency_ms", {{"probe", o.probe_latency_ms}, {"tissue", o.tissue_latency_ms}}},
                           {"wall_seconds", wall_s},
                           {"interrupted", interrupted},
                           {"table_ii_servoing", t2.json},
                           {"table_iii_tracking", t3.json},
                           {"fig5_ncc", ncc_json},
                           {"trials", nlohmann::json::array()}};
  for (const Trial& t : trials) {
    result["trials"].push_back(
        {{"name", t.name},
         {"motion", t.motion},
         {"axis", t.axis},
         {"motion_compensation", !t.no_mc},
         {"exit_code", t.exit_code},
         {"stop_reason", t.stop_reason},
         {"wall_seconds", t.wall_s},
         {"tracking",
          {{"translation_error_mm", num_or_null(t.trk_mm.mean)}, {"rotation_error_deg", num_or_null(t.trk_deg.mean)}}},
         {"servoing",
          {{"translation_error_mm", num_or_null(t.vs_mm.mean)}, {"rotation_error_deg", num_or_null(t.vs_deg.mean)}}},
         {"ncc_mean", num_or_null(t.ncc)}});
  }
  if (!o.json.empty()) {
    std::ofstream f(o.json);
    f << result.dump(2) << '\n';
    f.flush();
    if (!f) throw io::InputError("eval: cannot write '" + o.json + "'");
  }
  if (!o.report.empty()) {
    const std::filesystem::path dir(o.report);
    io::write_plot_png((dir / "fig5_ncc.png").string(), fig, 1000, 420);
    {
      std::ofstream f(dir / "eval.json");
      f << result.dump(2) << '\n';
    }
    io::ReportTable runs{"Trials", {"trial", "exit", "wall s", "report"}, {}};
    std::vector<std::string> data{"eval.json"};
    for (const Trial& t : trials) {
      char w[16];
      std::snprintf(w, sizeof w, "%.0f", t.wall_s);
      runs.rows.push_back({t.name, std::to_string(t.exit_code), w, "trials/" + t.name + "/index.html"});
      data.push_back("trials/" + t.name + "/index.html");
    }
    io::write_report_index(o.report, "tissue-scan eval: the paper's experiments on the bench world",
                           {t2.table, t3.table, t5, runs},
                           {{"fig5_ncc.png",
                             "NCC of each ultrasound frame with the first in-contact one while holding "
                             "a point, profile 3 along x, y, z, motion compensation on and off (the "
                             "paper's Fig. 5)."}},
                           data);
    std::fprintf(stderr, "eval: report in %s/index.html\n", o.report.c_str());
  }
  if (temporary) std::filesystem::remove_all(base, ec);
  if (interrupted) return 130;
  return failed ? kExitFailure : kExitOk;
}

}  // namespace

Subcommand eval_subcommand() {
  return {
      "eval",
      "Run the paper's evaluation (Tables II, III, Fig. 5) on the bench world and print it beside the "
      "paper's",
      [](CLI::App& sub) -> Action {
        auto o = std::make_shared<EvalOptions>();
        sub.add_option("--seed", o->seed, "Seed of every trial (motion, model errors, sensors)")->capture_default_str();
        sub.add_option("--seconds", o->seconds, "Duration of each trial (the paper's: 30 s)")
            ->check(CLI::Range(5.0, 600.0))
            ->capture_default_str();
        sub.add_option("--jobs", o->jobs, "Trials run at once (default: the machine's cores)")
            ->check(CLI::Range(1, 64));
        sub.add_option("--json", o->json, "Write the tables and every trial's figures as one JSON object here");
        sub.add_option("--report", o->report,
                       "Write a report here: index.html with the tables and Fig. 5, each trial's own report");
        sub.add_option("--texture", o->texture,
                       "Phantom texture image of every trial (default: the scan's, the in-vivo frame)");
        sub.add_option("--probe-latency-ms", o->probe_latency_ms,
                       "Every trial's probe delivery latency (scan --probe-latency-ms)")
            ->check(CLI::Range(0.0, 40.0))
            ->capture_default_str();
        sub.add_option("--tissue-latency-ms", o->tissue_latency_ms,
                       "Every trial's tissue delivery latency (scan --tissue-latency-ms)")
            ->check(CLI::Range(0.0, 100.0))
            ->capture_default_str();
        return [o] { return run_eval(*o); };
      }};
}

}  // namespace ts::app
