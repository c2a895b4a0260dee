// `tissue-scan track --pairs PAIRS.csv -o OUT.csv [--json]`: batch MedianFlow.
// PAIRS.csv: header ref,cur,x,y,w,h (image paths absolute or relative to the CSV's folder; the box
// in ref pixels, (x, y) its top-left corner). Rows with the same (ref, cur) share one pyramid pair.
// OUT.csv: ref,cur,x,y,w,h,ok, one row per input row in the same order, the box tracked into cur
// (the input box when ok is 0).
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <map>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "cli.hpp"
#include "ts/io/csv.hpp"
#include "ts/io/errors.hpp"
#include "ts/io/image_files.hpp"
#include "ts/io/json_output.hpp"
#include "ts/kernels/dispatch.hpp"
#include "ts/kernels/tracking/median_flow.hpp"

namespace ts::app {
namespace {

struct Options {
  std::string pairs, out;
  kernels::MedianFlowParams mf{};
  bool json = false;
};

std::string resolve(const std::filesystem::path& base, const std::string& p) {
  const std::filesystem::path path(p);
  return path.is_absolute() ? p : (base / path).string();
}

int run(const Options& o) {
  const io::CsvTable table = io::read_csv(o.pairs);
  const std::size_t c_ref = table.column("ref"), c_cur = table.column("cur"), c_x = table.column("x"),
                    c_y = table.column("y"), c_w = table.column("w"), c_h = table.column("h");
  const std::filesystem::path base = std::filesystem::path(o.pairs).parent_path();
  // Parse every row before any work, so a bad row costs nothing.
  std::vector<kernels::Box> boxes(table.rows.size());
  std::map<std::pair<std::string, std::string>, std::vector<std::size_t>> groups;
  std::vector<std::pair<std::string, std::string>> order;  // pairs in first-appearance order
  for (std::size_t r = 0; r < table.rows.size(); ++r) {
    const auto& row = table.rows[r];
    kernels::Box b{static_cast<float>(table.number(r, c_x)), static_cast<float>(table.number(r, c_y)),
                   static_cast<float>(table.number(r, c_w)), static_cast<float>(table.number(r, c_h))};
    if (!(b.w > 0.0f) || !(b.h > 0.0f)) {
      throw io::InputError(o.pairs + ":" + std::to_string(table.lines[r]) + ": the box is " + row[c_w] + " x " +
                           row[c_h] + " px; w and h must be positive");
    }
    if (row[c_ref].empty() || row[c_cur].empty()) {
      throw io::InputError(o.pairs + ":" + std::to_string(table.lines[r]) + ": empty 'ref' or 'cur' image path");
    }
    boxes[r] = b;
    const auto key = std::make_pair(row[c_ref], row[c_cur]);
    auto [it, fresh] = groups.try_emplace(key);
    if (fresh) order.push_back(key);
    it->second.push_back(r);
  }
  std::vector<kernels::MedianFlowResult> results(table.rows.size());
  kernels::MedianFlow mf(o.mf, 64);
  kernels::Pyramid ref(o.mf.lk.max_level), cur(o.mf.lk.max_level);
  std::vector<kernels::Box> group_boxes;
  std::vector<kernels::MedianFlowResult> group_out;
  double track_ms = 0.0;
  std::size_t done = 0;
  for (const auto& key : order) {
    const std::string ref_path = resolve(base, key.first), cur_path = resolve(base, key.second);
    const cv::Mat a = io::load_gray(ref_path), b = io::load_gray(cur_path);
    if (a.size() != b.size()) {
      throw io::InputError("'" + ref_path + "' is " + std::to_string(a.cols) + "x" + std::to_string(a.rows) + " but '" +
                           cur_path + "' is " + std::to_string(b.cols) + "x" + std::to_string(b.rows) +
                           ": a ref/cur pair must have one size");
    }
    if (a.cols < kernels::Pyramid::kMinLevelSide || a.rows < kernels::Pyramid::kMinLevelSide) {
      throw io::InputError("'" + ref_path + "' is " + std::to_string(a.cols) + "x" + std::to_string(a.rows) +
                           ": tracking needs at least 16x16 pixels");
    }
    const auto& rows = groups.at(key);
    group_boxes.clear();
    for (const std::size_t r : rows) group_boxes.push_back(boxes[r]);
    group_out.resize(rows.size());
    const auto t0 = std::chrono::steady_clock::now();
    ref.build(io::view_of(a));
    cur.build(io::view_of(b));
    mf.track(ref, cur, group_boxes, group_out);
    track_ms += std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    for (std::size_t i = 0; i < rows.size(); ++i) results[rows[i]] = group_out[i];
    ++done;
    if (order.size() > 1) std::fprintf(stderr, "\rtrack: pair %zu/%zu", done, order.size());
  }
  if (order.size() > 1) std::fputc('\n', stderr);

  std::FILE* f = std::fopen(o.out.c_str(), "w");
  if (f == nullptr) throw io::InputError("cannot write '" + o.out + "' (check the folder exists and is writable)");
  std::fprintf(f, "ref,cur,x,y,w,h,ok\n");
  std::size_t ok = 0;
  for (std::size_t r = 0; r < table.rows.size(); ++r) {
    const auto& row = table.rows[r];
    const auto& res = results[r];
    ok += res.ok ? 1 : 0;
    std::fprintf(f, "%s,%s,%.4f,%.4f,%.4f,%.4f,%d\n", io::csv_field(row[c_ref]).c_str(),
                 io::csv_field(row[c_cur]).c_str(), static_cast<double>(res.box.x), static_cast<double>(res.box.y),
                 static_cast<double>(res.box.w), static_cast<double>(res.box.h), res.ok ? 1 : 0);
  }
  const bool write_failed = std::ferror(f) != 0;
  if (std::fclose(f) != 0 || write_failed) throw io::InputError("writing '" + o.out + "' failed (disk full?)");
  const std::size_t rois = table.rows.size();
  if (o.json) {
    io::emit_json_object({{"rois", rois},
                          {"ok", ok},
                          {"failed", rois - ok},
                          {"pairs", order.size()},
                          {"total_track_ms", track_ms},
                          {"ms_per_roi", rois > 0 ? track_ms / static_cast<double>(rois) : 0.0},
                          {"grid", o.mf.grid},
                          {"window", o.mf.lk.window},
                          {"levels", o.mf.lk.max_level + 1},
                          {"simd_target", kernels::active_target()},
                          {"output", o.out}});
  } else {
    std::printf("%s: %zu of %zu ROIs tracked over %zu image pair(s), %.2f ms of tracking (%s)\n", o.out.c_str(), ok,
                rois, order.size(), track_ms, kernels::active_target().c_str());
  }
  return kExitOk;
}

}  // namespace

Subcommand track_subcommand() {
  return {"track", "Batch MedianFlow: track boxes from ref to cur images listed in a CSV", [](CLI::App& sub) -> Action {
            auto o = std::make_shared<Options>();
            sub.add_option("--pairs", o->pairs,
                           "CSV with header ref,cur,x,y,w,h (paths relative to the CSV's folder; box in ref pixels, "
                           "x,y its top-left corner)")
                ->required();
            sub.add_option("-o,--output", o->out, "Output CSV: ref,cur,x,y,w,h,ok per input row")->required();
            sub.add_option("--grid", o->mf.grid, "MedianFlow points per side of each box's lattice")
                ->check(CLI::Range(2, 20))
                ->capture_default_str();
            sub.add_option("--window", o->mf.lk.window, "Lucas-Kanade window side in pixels (odd)")
                ->check(CLI::Range(3, kernels::kMaxFlowWindow) & CLI::Validator(
                                                                     [](std::string& v) {
                                                                       return !v.empty() && (v.back() - '0') % 2 == 1
                                                                                  ? std::string()
                                                                                  : std::string("must be odd");
                                                                     },
                                                                     "ODD"))
                ->capture_default_str();
            sub.add_option("--max-level", o->mf.lk.max_level, "Coarsest pyramid level (0 = no pyramid)")
                ->check(CLI::Range(0, 8))
                ->capture_default_str();
            sub.add_flag("--json", o->json, "Print one JSON object on stdout (rois, ok, total_track_ms, ...)");
            return [o] { return run(*o); };
          }};
}

}  // namespace ts::app
