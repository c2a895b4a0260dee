// The ELAS integer kernels: every compiled SIMD target bit-exact against the scalar reference,
// at odd sizes and misalignments.
#include <algorithm>
#include <array>
#include <bit>
#include <catch2/catch.hpp>
#include <cmath>
#include <cstdint>
#include <random>
#include <stdexcept>
#include <vector>

#include "ts/kernels/dispatch.hpp"
#include "ts/kernels/stereo/elas_kernels.hpp"

using namespace ts::kernels;
using namespace ts::kernels::stereo;
using ts::Image;
using ts::ImageView;

namespace {

// A random grey image at an offset inside a buffer with a ragged stride.
struct Gray {
  std::vector<std::uint8_t> buf;
  ImageView<std::uint8_t> view;
  Gray(int w, int h, int offset, std::mt19937& rng) {
    const int stride = w + offset + 3;
    buf.resize(static_cast<std::size_t>(stride * h + offset + 16));
    std::uniform_int_distribution<int> byte(0, 255);
    for (auto& b : buf) {
      b = static_cast<std::uint8_t>(byte(rng));
    }
    view = ImageView<std::uint8_t>(buf.data() + offset, w, h, stride);
  }
};

template <typename T>
bool same(const ImageView<const T>& a, const ImageView<const T>& b) {
  for (int y = 0; y < a.height(); ++y) {
    for (int x = 0; x < a.row_elements(); ++x) {
      if (a.row(y)[x] != b.row(y)[x]) {
        return false;
      }
    }
  }
  return true;
}

}  // namespace

TEST_CASE("Sobel and descriptors: every target matches the reference", "[kernels][stereo][elas]") {
  std::mt19937 rng(7);
  for (const int w : {7, 16, 33, 65, 130}) {
    for (const int offset : {0, 1, 5}) {
      Gray img(w, 11, offset, rng);
      Image<std::uint8_t> du_ref(w, 11), dv_ref(w, 11), desc_ref(w, 11, kDescBytes);
      sobel_ref(img.view, du_ref, dv_ref);
      descriptor_ref(du_ref.cview(), dv_ref.cview(), desc_ref);
      for (const auto& t : simd_targets()) {
        INFO("target " << t.name << " width " << w << " offset " << offset);
        const ScopedTarget only(t.id);
        Image<std::uint8_t> du(w, 11), dv(w, 11), desc(w, 11, kDescBytes);
        sobel(img.view, du, dv);
        CHECK(same(du.cview(), du_ref.cview()));
        CHECK(same(dv.cview(), dv_ref.cview()));
        descriptor(du_ref.cview(), dv_ref.cview(), desc);
        CHECK(same(desc.cview(), desc_ref.cview()));
      }
    }
  }
}

TEST_CASE("Sobel follows libelas's definition and sign", "[kernels][stereo][elas]") {
  // A horizontal ramp rising to the right: du = (S(u-1) - S(u+1)) >> 2 + 128 < 128.
  Image<std::uint8_t> img(8, 5), du(8, 5), dv(8, 5);
  for (int y = 0; y < 5; ++y) {
    for (int x = 0; x < 8; ++x) {
      img.at(x, y) = static_cast<std::uint8_t>(10 * x);
    }
  }
  sobel_ref(img.cview(), du, dv);
  CHECK(du.at(3, 2) == 128 - 20);  // S differs by 4 * 20 = 80 over two columns; >> 2 = 20
  CHECK(dv.at(3, 2) == 128);
  CHECK(du.at(0, 2) == 128);  // border
  const std::uint8_t d16[16] = {128, 130, 126, 128, 128, 128, 128, 128, 128, 128, 128, 128, 128, 128, 128, 138};
  CHECK(descriptor_texture(d16) == 14);
}

TEST_CASE("Support decisions: every target matches the reference", "[kernels][stereo][elas]") {
  std::mt19937 rng(11);
  std::uniform_int_distribution<int> byte(0, 255);
  std::vector<std::uint8_t> right(16 * 400 + 64), left(16 * 4 + 3);
  for (auto& b : right) {
    b = static_cast<std::uint8_t>(byte(rng));
  }
  for (auto& b : left) {
    b = static_cast<std::uint8_t>(byte(rng));
  }
  const std::uint8_t* r_at_u = right.data() + 16 * 300 + 1;  // misaligned
  const std::uint8_t* ls[4] = {left.data() + 3, left.data(), left.data() + 20, left.data() + 40};
  const std::uint8_t* rs[4] = {r_at_u, r_at_u + 16 * 3 + 2, r_at_u - 16 * 2, r_at_u + 5};
  for (const int count : {1, 3, 4, 5, 17, 64, 255}) {
    for (const bool asc : {true, false}) {
      const auto want = support_best_run_ref(ls, rs, -3, count, asc);
      for (const auto& t : simd_targets()) {
        INFO("target " << t.name << " count " << count << " ascending " << asc);
        const ScopedTarget only(t.id);
        const auto got = support_best_run(ls, rs, -3, count, asc);
        CHECK(got.best == want.best);
        CHECK(got.second == want.second);
        CHECK(got.index == want.index);
      }
    }
  }
}

TEST_CASE("Support decisions keep the smaller disparity on ties", "[kernels][stereo][elas]") {
  // All four corners identical and the right row constant: every disparity costs the same.
  // Runs reach descriptors 64 - (2 + 22) .. 64 + 30 of the 128 in the buffer.
  std::vector<std::uint8_t> right(16 * 128, 100), left(16, 110);
  const std::uint8_t* ls[4] = {left.data(), left.data(), left.data(), left.data()};
  const std::uint8_t* rs[4] = {right.data() + 16 * 64, right.data() + 16 * 64, right.data() + 16 * 64,
                               right.data() + 16 * 64};
  for (const auto& t : simd_targets()) {
    INFO("target " << t.name);
    const ScopedTarget only(t.id);
    const auto asc = support_best_run(ls, rs, 2, 23, true);
    CHECK(asc.index == 0);
    CHECK(asc.best == 4 * 160u);
    CHECK(asc.second == 4 * 160u);
    CHECK(support_best_run(ls, rs, -30, 23, false).index == 22);
  }
}

TEST_CASE("Triangle scan: every target writes the reference's pixels", "[kernels][stereo][elas]") {
  // Overlapping random triangles (later ones overwrite), some reaching past the map's rows and
  // columns, some with two corners in one column, one with all three in a row.
  std::mt19937 rng(21);
  const int w = 83, h = 47;
  std::uniform_real_distribution<float> cu(-10.0f, 95.0f), cv(-12.0f, 60.0f), slope(-1.5f, 1.5f), offset(-20.0f, 90.0f);
  std::vector<TriangleScan> scans;
  for (int k = 0; k < 300; ++k) {
    std::array<std::array<float, 2>, 3> c{};
    for (auto& p : c) {
      p = {std::round(cu(rng)), std::round(cv(rng))};
    }
    if (k % 17 == 0) {
      c[1][0] = c[0][0];
    }
    if (k % 23 == 0) {
      c[2][1] = c[1][1] = c[0][1];
    }
    // NOLINTNEXTLINE(clang-analyzer-cplusplus.Move): std::sort moves whole elements, the analyser loses track
    std::sort(c.begin(), c.end(), [](const auto& a, const auto& b) { return a[0] < b[0]; });
    if (c[2][0] <= c[0][0]) {
      continue;
    }
    TriangleScan sc;
    sc.au = c[0][0];
    sc.av = c[0][1];
    sc.bu = c[1][0];
    sc.bv = c[1][1];
    sc.ac = (c[2][1] - sc.av) / (c[2][0] - sc.au);
    sc.ab = sc.bu > sc.au ? (sc.bv - sc.av) / (sc.bu - sc.au) : 0.0f;
    sc.bc = c[2][0] > sc.bu ? (c[2][1] - sc.bv) / (c[2][0] - sc.bu) : 0.0f;
    sc.u_begin = std::max(static_cast<int>(sc.au), 2);
    sc.u_end = std::min(static_cast<int>(c[2][0]), w - 2);
    // The row bound: the corners' rows with a margin (as Elas gives it), or one that clips.
    sc.v_begin = static_cast<int>(std::min({c[0][1], c[1][1], c[2][1]})) - 1;
    sc.v_end = static_cast<int>(std::max({c[0][1], c[1][1], c[2][1]})) + 2;
    if (k % 5 == 0) {
      sc.v_begin += 3;
      sc.v_end -= 4;
    }
    // Each triangle its own plane; every seventh far outside the clamp (both signs), every third
    // without a prior.
    sc.pa = slope(rng);
    sc.pb = slope(rng);
    sc.pc = k % 7 == 3 ? (k % 2 == 0 ? 3e7f : -3e7f) : offset(rng);
    sc.valid = k % 3 != 0;
    if (sc.u_end > sc.u_begin) {
      scans.push_back(sc);
    }
  }
  auto run = [&](const std::vector<TriangleScan>& list, auto&& fn) {
    Image<std::int16_t> map(w, h);
    for (int v = 0; v < h; ++v) {
      std::fill(map.row(v), map.row(v) + w, kNoPlane);
    }
    fn(std::span<const TriangleScan>(list), map.view());
    return map;
  };
  auto ref_fn = [](std::span<const TriangleScan> s, ImageView<std::int16_t> m) { scan_triangles_ref(s, m); };
  const auto ref = run(scans, ref_fn);
  // The order matters (the triangles overlap): the same list reversed leaves other values.
  const auto reversed = run(std::vector<TriangleScan>(scans.rbegin(), scans.rend()), ref_fn);
  int covered = 0;
  for (int v = 0; v < h; ++v) {
    for (int u = 0; u < w; ++u) {
      covered += ref.row(v)[u] != kNoPlane ? 1 : 0;
    }
  }
  CHECK(covered > w * h / 2);
  CHECK_FALSE(same(reversed.cview(), ref.cview()));
  {
    // Each triangle scanned alone holds its plane, clamped and truncated, with its validity.
    int pixels = 0, wrong = 0;
    for (const TriangleScan& s : scans) {
      const auto alone = run({s}, ref_fn);
      for (int v = 0; v < h; ++v) {
        for (int u = 0; u < w; ++u) {
          const std::int16_t code = alone.row(v)[u];
          if (code == kNoPlane) {
            continue;
          }
          ++pixels;
          // (In double here: this file may contract the float expression, which can move the
          // truncation by one.)
          const double x = static_cast<double>(s.pa) * u + static_cast<double>(s.pb) * v + static_cast<double>(s.pc);
          const int d = std::clamp(static_cast<int>(std::clamp(x, -1e7, 1e7)), -kPlaneClamp, kPlaneClamp);
          wrong += plane_valid(code) != s.valid || std::abs(plane_disparity(code) - d) > 1 ? 1 : 0;
        }
      }
    }
    CHECK(pixels > w * h);
    CHECK(wrong == 0);
  }
  int clamped = 0;
  for (int v = 0; v < h; ++v) {
    for (int u = 0; u < w; ++u) {
      const std::int16_t c = ref.row(v)[u];
      clamped += c != kNoPlane && std::abs(plane_disparity(c)) == kPlaneClamp ? 1 : 0;
    }
  }
  CHECK(clamped > 0);  // the clamp is exercised
  for (const auto& t : simd_targets()) {
    INFO("target " << t.name);
    const ScopedTarget only(t.id);
    const auto got =
        run(scans, [](std::span<const TriangleScan> s, ImageView<std::int16_t> m) { scan_triangles(s, m); });
    CHECK(same(got.cview(), ref.cview()));
  }
}

TEST_CASE("Neighbouring cells' candidate lists are merged with their membership", "[kernels][stereo][elas]") {
  constexpr int kStride = 5;
  // [count, d...] per cell: {3, 7, 9}, {}, {7, 8, 9, 40}.
  const std::vector<std::int16_t> cells{3, 3, 7, 9, 0, 0, 0, 0, 0, 0, 4, 7, 8, 9, 40};
  std::vector<std::int16_t> pairs(3 * 8, -1);
  merge_cell_pairs(cells.data(), 3, kStride, pairs.data(), 8);
  auto e = [](int flags, int d) { return static_cast<std::int16_t>(flags << kPairFlagShift | d); };
  CHECK(std::vector<std::int16_t>(pairs.begin(), pairs.begin() + 4) ==
        std::vector<std::int16_t>{3, e(1, 3), e(1, 7), e(1, 9)});
  CHECK(std::vector<std::int16_t>(pairs.begin() + 8, pairs.begin() + 13) ==
        std::vector<std::int16_t>{4, e(2, 7), e(2, 8), e(2, 9), e(2, 40)});
  CHECK(std::vector<std::int16_t>(pairs.begin() + 16, pairs.begin() + 21) ==
        std::vector<std::int16_t>{4, e(1, 7), e(1, 8), e(1, 9), e(1, 40)});
  // Cells 0 and 2 as neighbours: shared disparities carry both flags.
  const std::vector<std::int16_t> two{3, 3, 7, 9, 0, 4, 7, 8, 9, 40};
  merge_cell_pairs(two.data(), 2, kStride, pairs.data(), 8);
  CHECK(std::vector<std::int16_t>(pairs.begin(), pairs.begin() + 6) ==
        std::vector<std::int16_t>{5, e(1, 3), e(3, 7), e(2, 8), e(3, 9), e(2, 40)});
  CHECK_THROWS_AS(merge_cell_pairs(two.data(), 2, kStride, pairs.data(), 5), std::invalid_argument);
  const std::vector<std::int16_t> bad{1, 5000, 0, 0, 0};
  CHECK_THROWS_AS(merge_cell_pairs(bad.data(), 1, kStride, pairs.data(), 8), std::invalid_argument);
}

TEST_CASE("Cell lists read off bitsets are the cells' lists and their merged pairs", "[kernels][stereo][elas]") {
  // Random disparity sets over three 64-bit words (some empty, some sharing most of a neighbour's).
  std::mt19937 rng(17);
  constexpr int kWords = 3, kCells = 9, kStride = 64 * kWords + 1;
  std::vector<std::uint64_t> sets(static_cast<std::size_t>(kCells * kWords));
  std::uniform_int_distribution<int> pick(0, 64 * kWords - 1);
  for (int c = 0; c < kCells; ++c) {
    std::uint64_t* set = sets.data() + c * kWords;
    if (c % 4 == 2) {
      continue;  // empty
    }
    if (c % 3 == 1) {
      std::copy(set - kWords, set, set);  // the left neighbour's, then a few more
    }
    for (int k = 0; k < 6 + c; ++k) {
      const int d = pick(rng);
      set[d / 64] |= std::uint64_t{1} << (d % 64);
    }
  }
  std::vector<std::int16_t> cells(static_cast<std::size_t>(kCells * kStride), -1), pairs(cells.size(), -1);
  cell_lists_from_bits(sets.data(), kCells, kWords, cells.data(), pairs.data(), kStride);
  std::vector<std::int16_t> merged(cells.size(), -1);
  merge_cell_pairs(cells.data(), kCells, kStride, merged.data(), kStride);
  for (int c = 0; c < kCells; ++c) {
    INFO("cell " << c);
    const std::int16_t* cell = cells.data() + c * kStride;
    std::vector<std::int16_t> want;
    for (int d = 0; d < 64 * kWords; ++d) {
      if ((sets[static_cast<std::size_t>(c * kWords + d / 64)] >> (d % 64)) & 1) {
        want.push_back(static_cast<std::int16_t>(d));
      }
    }
    CHECK(std::vector<std::int16_t>(cell + 1, cell + 1 + cell[0]) == want);
    const std::int16_t* pair = pairs.data() + c * kStride;
    const std::int16_t* ref = merged.data() + c * kStride;
    CHECK(std::vector<std::int16_t>(pair, pair + 1 + pair[0]) == std::vector<std::int16_t>(ref, ref + 1 + ref[0]));
  }
}

TEST_CASE("Dense matching rows: every target matches the reference", "[kernels][stereo][elas]") {
  std::mt19937 rng(3);
  // Wide enough that whole 16-pixel groups lie past disp_max from both edges (the paths without
  // per-lane limits) and narrow cells still straddle groups.
  const int w = 211, h = 23;
  Gray a(w, h, 0, rng), b(w, h, 0, rng);
  Image<std::uint8_t> du(w, h), dv(w, h), dl(w, h, kDescBytes), dr(w, h, kDescBytes);
  sobel_ref(a.view, du, dv);
  descriptor_ref(du.cview(), dv.cview(), dl);
  sobel_ref(b.view, du, dv);
  descriptor_ref(du.cview(), dv.cview(), dr);
  // A grid row of cells (stride 8: count, then up to 7 sorted disparities in 0..66), every fourth
  // one empty.
  constexpr int kStride = 8;
  const int n_cells = 13;
  std::vector<std::int16_t> cells(static_cast<std::size_t>(n_cells * kStride), 0);
  std::uniform_int_distribution<int> cell_len(1, kStride - 1), cell_d(0, 66);
  for (int c = 0; c < n_cells; ++c) {
    std::vector<int> ds;
    const int len = c % 4 == 1 ? 0 : cell_len(rng);
    for (int k = 0; k < len; ++k) {
      ds.push_back(cell_d(rng));
    }
    std::sort(ds.begin(), ds.end());
    ds.erase(std::unique(ds.begin(), ds.end()), ds.end());
    cells[static_cast<std::size_t>(c * kStride)] = static_cast<std::int16_t>(ds.size());
    for (std::size_t k = 0; k < ds.size(); ++k) {
      cells[static_cast<std::size_t>(c * kStride) + 1 + k] = static_cast<std::int16_t>(ds[k]);
    }
  }
  std::vector<std::int16_t> pairs(static_cast<std::size_t>(n_cells * 2 * kStride));
  merge_cell_pairs(cells.data(), n_cells, kStride, pairs.data(), 2 * kStride);
  // Plane codes: runs of 1..8 pixels without a triangle or of one plane (a, b, c, valid: gentle,
  // falling, steep, two without a prior, one far outside the disparities, clamped).
  const float planes[6][4] = {{0.05f, 0.3f, 12.0f, 1.0f}, {-0.2f, 0.1f, 30.0f, 1.0f}, {0.0f, 0.0f, 40.0f, 0.0f},
                              {0.6f, -0.2f, 5.0f, 1.0f},  {0.01f, 0.5f, 50.0f, 0.0f}, {0.0f, 0.0f, -3e7f, 1.0f}};
  Image<std::int16_t> codes(w, h);
  std::uniform_int_distribution<int> run_len(1, 8), which(-1, 5);
  for (int v = 0; v < h; ++v) {
    for (int u = 0; u < w;) {
      const int t = which(rng);
      for (int e = std::min(w, u + run_len(rng)); u < e; ++u) {
        if (t < 0) {
          codes.row(v)[u] = kNoPlane;
          continue;
        }
        const float* pl = planes[t];
        const float x = pl[0] * static_cast<float>(u) + pl[1] * static_cast<float>(v) + pl[2];
        codes.row(v)[u] = plane_code(static_cast<int>(std::clamp(x, -2e6f, 2e6f)), pl[3] != 0.0f);
      }
    }
  }
  const int prior_r3[4] = {-9, -5, -1, 0};
  const int prior_r2[3] = {-14, -9, -2};
  const int prior_r7[8] = {-20, -15, -11, -8, -5, -3, -1, 0};  // too wide for the lookup table
  for (const bool dense : {false, true}) {
    for (const int sign : {1, -1}) {
      for (const int radius : {2, 3, 7}) {
        const int texture = radius == 2 ? 30 : 0;
        MatchRowArgs args;
        args.width = w;
        args.other_sign = sign;
        args.cells = cells.data();
        args.cell_stride = kStride;
        args.pairs = pairs.data();
        args.pair_stride = 2 * kStride;
        args.grid_size = radius == 3 ? 20 : 17;
        REQUIRE(n_cells * args.grid_size >= w - 2);
        args.disp_max = 64;
        args.band_radius = radius;
        args.prior = radius == 2 ? prior_r2 : radius == 3 ? prior_r3 : prior_r7;
        args.match_texture = texture;
        args.dense = dense;
        auto run_all = [&](Image<float>& out, Image<float>& sub, auto&& fn) {
          for (int v = 0; v < h; ++v) {
            const int vd = std::clamp(v, 2, h - 3);
            args.v = v;
            args.own_row = (sign > 0 ? dl : dr).row(vd);
            args.other_row = (sign > 0 ? dr : dl).row(vd);
            args.plane_row = codes.row(v);
            args.out_row = out.row(v);
            args.sub_row = v % 5 == 4 ? nullptr : sub.row(v);
            // Segments of 1 .. 23 pixels at every alignment (one group, a partial one, several).
            static constexpr int kLen[] = {13, 1, 20, 7, 16, 17, 4, 23, 5, 9};
            for (int u0 = 2, k = v; u0 < w - 2; ++k) {
              args.u_begin = u0;
              args.u_end = std::min(u0 + kLen[k % 10], w - 2);
              fn(args);
              u0 = args.u_end;
            }
          }
        };
        // Every pixel of the matched ranges is written (a disparity or no_match); the two border
        // columns each side are not.
        constexpr float kUnwritten = 12345.0f;
        auto unwritten = [&](int w_, int h_) {
          Image<float> img(w_, h_);
          for (int v = 0; v < h_; ++v) {
            std::fill(img.row(v), img.row(v) + w_, kUnwritten);
          }
          return img;
        };
        args.no_match = -7.0f;
        Image<float> out_ref = unwritten(w, h), sub_ref(w, h);
        run_all(out_ref, sub_ref, [](const MatchRowArgs& x) { match_row_ref(x); });
        int matched = 0, none = 0, untouched = 0;
        for (int v = 0; v < h; ++v) {
          for (int u = 0; u < w; ++u) {
            const float o = out_ref.row(v)[u];
            const bool border = u < 2 || u >= w - 2;
            matched += o >= 0 && o != kUnwritten ? 1 : 0;
            none += o == -7.0f ? 1 : 0;
            untouched += (o == kUnwritten) != border ? 1 : 0;
          }
        }
        CHECK(matched > w * h / 3);  // the case exercises matching, not only skipped pixels
        CHECK(none > 0);
        CHECK(matched + none == (w - 4) * h);
        CHECK(untouched == 0);
        for (const auto& t : simd_targets()) {
          INFO("target " << t.name << " dense " << dense << " sign " << sign << " radius " << radius);
          const ScopedTarget only(t.id);
          Image<float> out = unwritten(w, h), sub(w, h);
          run_all(out, sub, [](const MatchRowArgs& x) { match_row(x); });
          CHECK(same(out.cview(), out_ref.cview()));
          CHECK(same(sub.cview(), sub_ref.cview()));
        }
      }
    }
  }
}

TEST_CASE("Lattice consistency counts: every target matches the reference", "[kernels][stereo][elas]") {
  std::mt19937 rng(11);
  std::uniform_int_distribution<int> disp(-1, 40);
  for (const int radius : {0, 2, 5}) {
    for (const int w : {1, 37, 145}) {
      const int h = 23;
      Image<std::int16_t> pad(w + 2 * radius, h + 2 * radius);
      for (int y = 0; y < pad.height(); ++y) {
        for (int x = 0; x < pad.width(); ++x) {
          const bool border = x < radius || y < radius || x >= w + radius || y >= h + radius;
          const int d = disp(rng);
          pad.row(y)[x] = static_cast<std::int16_t>(border || d > 30 ? -1 : d);  // a quarter invalid
        }
      }
      Image<std::int16_t> ref(w, h);
      support_counts_ref(pad.cview(), radius, 5, ref);
      int counted = 0;
      for (int y = 0; y < h; ++y) {
        for (int x = 0; x < w; ++x) {
          counted += ref.row(y)[x] > 1 ? 1 : 0;
        }
      }
      CHECK((radius == 0 || w == 1 || counted > w * h / 4));  // agreement is exercised
      for (const auto& t : simd_targets()) {
        INFO("target " << t.name << " radius " << radius << " width " << w);
        const ScopedTarget only(t.id);
        Image<std::int16_t> out(w, h);
        support_counts(pad.cview(), radius, 5, out);
        CHECK(same(out.cview(), ref.cview()));
      }
    }
  }
  Image<std::int16_t> pad(10, 10), small(4, 4);
  CHECK_THROWS_AS(support_counts(pad.cview(), 2, 5, small), std::invalid_argument);
}

TEST_CASE("Left/right check and output rows: every target matches the reference", "[kernels][stereo][elas]") {
  std::mt19937 rng(17);
  std::uniform_real_distribution<float> disp(-3.0f, 40.0f);
  std::uniform_int_distribution<int> coin(0, 3);
  for (const int w : {1, 15, 16, 17, 97, 720}) {
    std::vector<float> left(static_cast<std::size_t>(w)), right(left.size()), raw(left.size()), off(left.size());
    for (std::size_t i = 0; i < left.size(); ++i) {
      // Integer disparities mostly (as matched), some fractional and some invalid.
      left[i] = coin(rng) == 0 ? disp(rng) : std::floor(disp(rng));
      right[i] = std::floor(disp(rng));
      raw[i] = coin(rng) == 0 ? -10.0f : left[i] + (coin(rng) == 0 ? 1.0f : 0.0f);
      off[i] = disp(rng) / 80.0f;
    }
    std::vector<float> ref = left;
    lr_check_row_ref(ref.data(), right.data(), w, 2.0f, -10.0f);
    std::vector<float> out_ref(left.size()), out_ref2(left.size());
    const int n_ref = compose_row_ref(ref.data(), raw.data(), off.data(), out_ref.data(), w, -1.0f);
    const int n_ref2 = compose_row_ref(ref.data(), nullptr, off.data(), out_ref2.data(), w, -1.0f);
    if (w == 720) {  // the checks keep some and drop some
      const auto kept = std::count_if(ref.begin(), ref.end(), [](float d) { return d >= 0; });
      CHECK(kept > 10);
      CHECK(kept < std::count_if(
                       left.begin(), left.end(), [](float d) { return d >= 0; }));
    }
    for (const auto& t : simd_targets()) {
      INFO("target " << t.name << " width " << w);
      const ScopedTarget only(t.id);
      std::vector<float> got = left;
      lr_check_row(got.data(), right.data(), w, 2.0f, -10.0f);
      CHECK(got == ref);
      std::vector<float> out(left.size()), out2(left.size());
      CHECK(compose_row(ref.data(), raw.data(), off.data(), out.data(), w, -1.0f) == n_ref);
      CHECK(out == out_ref);
      CHECK(compose_row(ref.data(), nullptr, off.data(), out2.data(), w, -1.0f) == n_ref2);
      CHECK(out2 == out_ref2);
    }
  }
}

TEST_CASE("Left/right check on smooth rows (the permute path) matches the reference", "[kernels][stereo][elas]") {
  // Disparities that vary slowly along the row, as matched maps do, so that most vectors find
  // their right pixels in a 32-pixel window; some jumps, invalid and fractional values, and
  // right values that agree, disagree by 2 (kept) or 3 (dropped), or are invalid.
  std::mt19937 rng(29);
  std::uniform_int_distribution<int> coin(0, 9);
  for (const int w : {64, 97, 720}) {
    std::vector<float> left(static_cast<std::size_t>(w)), right(left.size());
    for (int u = 0; u < w; ++u) {
      const float base = std::floor(20.0f + 6.0f * std::sin(static_cast<float>(u) / 37.0f)) + (u / 150) % 2 * 12.0f;
      const int c = coin(rng);
      left[static_cast<std::size_t>(u)] = c == 0 ? -10.0f : c == 1 ? base + 0.5f : base;
      right[static_cast<std::size_t>(u)] = c == 2 ? -10.0f : base + static_cast<float>(coin(rng) % 4);
    }
    std::vector<float> ref = left;
    lr_check_row_ref(ref.data(), right.data(), w, 2.0f, -10.0f);
    const auto kept = std::count_if(ref.begin(), ref.end(), [](float d) { return d >= 0; });
    CHECK(kept > w / 5);
    CHECK(kept < std::count_if(
                     left.begin(), left.end(), [](float d) { return d >= 0; }));
    for (const auto& t : simd_targets()) {
      INFO("target " << t.name << " width " << w);
      const ScopedTarget only(t.id);
      std::vector<float> got = left;
      lr_check_row(got.data(), right.data(), w, 2.0f, -10.0f);
      CHECK(got == ref);
    }
  }
}

TEST_CASE("Row and column gap interpolation: every target matches the reference", "[kernels][stereo][elas]") {
  std::mt19937 rng(23);
  std::uniform_real_distribution<float> disp(0.0f, 30.0f);
  std::uniform_int_distribution<int> run(1, 9), coin(0, 2);
  for (const int w : {1, 17, 45}) {
    const int h = 61;
    Image<float> map(w, h);
    for (int u = 0; u < w; ++u) {  // columns of valid and invalid runs; one column all invalid
      for (int v = 0; v < h;) {
        const bool valid = (w == 1 || u != w / 2) && coin(rng) != 0;
        for (int e = std::min(h, v + run(rng)); v < e; ++v) {
          map.row(v)[u] = valid ? std::floor(disp(rng) / 8.0f) * 8.0f + (coin(rng) == 0 ? 1.0f : 0.0f) : -10.0f;
        }
      }
    }
    // Column 0: invalid at both ends (extrapolated) with a one-pixel gap (interpolated).
    map.row(0)[0] = map.row(h - 1)[0] = map.row(11)[0] = -10.0f;
    map.row(10)[0] = map.row(12)[0] = 8.0f;
    // Row 1: invalid at both ends with a one-pixel gap, for the rows (when the row is long enough).
    if (w >= 5) {
      map.row(1)[0] = map.row(1)[w - 1] = map.row(1)[2] = -10.0f;
      map.row(1)[1] = map.row(1)[3] = 16.0f;
    }
    for (const bool rows : {false, true}) {
      for (const bool extrapolate : {false, true}) {
        for (const int gap : {3, 5000}) {
          auto apply = [&](Image<float>& m, bool reference) {
            if (rows) {
              reference ? interpolate_rows_ref(m, gap, extrapolate) : interpolate_rows(m, gap, extrapolate);
            } else {
              reference ? interpolate_columns_ref(m, gap, extrapolate) : interpolate_columns(m, gap, extrapolate);
            }
          };
          Image<float> ref = map.clone();
          apply(ref, true);
          CHECK((same(ref.cview(), map.cview()) == (rows && w < 5)));  // something was filled
          for (const auto& t : simd_targets()) {
            INFO("target " << t.name << " width " << w << " gap " << gap << " extrapolate " << extrapolate << " rows "
                           << rows);
            const ScopedTarget only(t.id);
            Image<float> got = map.clone();
            apply(got, false);
            CHECK(same(got.cview(), ref.cview()));
          }
        }
      }
    }
  }
}

TEST_CASE("Segment neighbour bits: every target matches the reference", "[kernels][stereo][elas]") {
  std::mt19937 rng(29);
  std::uniform_int_distribution<int> disp(-2, 6);
  for (const int w : {1, 5, 31, 32, 33, 130, 720}) {
    std::vector<float> row(static_cast<std::size_t>(w)), up(row.size());
    for (std::size_t i = 0; i < row.size(); ++i) {
      row[i] = static_cast<float>(disp(rng)) * 0.75f;  // steps of 0.75: some within 1, some not
      up[i] = static_cast<float>(disp(rng)) * 0.75f;
    }
    const std::size_t words = static_cast<std::size_t>((w + 63) / 64);
    for (const bool with_up : {true, false}) {
      std::vector<std::uint64_t> v_ref(words, ~0ull), l_ref(words, ~0ull), u_ref(words, ~0ull);
      segment_masks_row_ref(row.data(), with_up ? up.data() : nullptr, w, 1.0f, v_ref.data(), l_ref.data(),
                            u_ref.data());
      int ones = 0;
      for (std::size_t k = 0; k < words; ++k) {
        ones += std::popcount(l_ref[k]) + std::popcount(u_ref[k]);
      }
      CHECK((w < 31 || ones > w / 8));
      for (const auto& t : simd_targets()) {
        INFO("target " << t.name << " width " << w << " up " << with_up);
        const ScopedTarget only(t.id);
        std::vector<std::uint64_t> v(words, ~0ull), l(words, ~0ull), u(words, ~0ull);
        segment_masks_row(row.data(), with_up ? up.data() : nullptr, w, 1.0f, v.data(), l.data(), u.data());
        CHECK(v == v_ref);
        CHECK(l == l_ref);
        CHECK(u == u_ref);
      }
    }
  }
}

TEST_CASE("Adaptive mean and median passes: every target matches the reference", "[kernels][stereo][elas]") {
  std::mt19937 rng(21);
  std::uniform_real_distribution<float> disp(10.0f, 14.0f);
  std::uniform_int_distribution<int> hole(0, 11);
  for (const int w : {3, 9, 40, 77}) {
    const int h = 13;
    Image<float> src(w, h);
    for (int v = 0; v < h; ++v) {
      for (int u = 0; u < w; ++u) {
        src.at(u, v) = hole(rng) == 0 ? -10.0f : (u > w / 2 ? 30.0f : 0.0f) + disp(rng);
      }
    }
    for (const bool horizontal : {true, false}) {
      Image<float> mean_ref(w, h), med_ref(w, h);
      adaptive_mean_pass_ref(src.cview(), mean_ref, horizontal);
      median_pass_ref(src.cview(), med_ref, horizontal);
      for (const auto& t : simd_targets()) {
        INFO("target " << t.name << " width " << w << " horizontal " << horizontal);
        const ScopedTarget only(t.id);
        Image<float> mean(w, h), med(w, h);
        adaptive_mean_pass(src.cview(), mean, horizontal);
        median_pass(src.cview(), med, horizontal);
        CHECK(same(med.cview(), med_ref.cview()));
        int bad = 0;
        for (int v = 0; v < h; ++v) {
          for (int u = 0; u < w; ++u) {
            bad += std::abs(mean.at(u, v) - mean_ref.at(u, v)) <= 1e-5f * std::abs(mean_ref.at(u, v)) ? 0 : 1;
          }
        }
        CHECK(bad == 0);
      }
    }
  }
  Image<float> a(4, 4), b(5, 4);
  CHECK_THROWS_AS(median_pass(a.cview(), b, true), std::invalid_argument);
}
