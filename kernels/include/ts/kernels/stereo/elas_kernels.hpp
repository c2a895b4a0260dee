// The integer kernels of ELAS (Geiger, Roser, Urtasun, ACCV 2010), each with a scalar reference
// (`*_ref`, the specification) and Highway SIMD paths under the one runtime dispatch. All are
// bit-exact across targets. Facts: ../shared/research/elas_anchor.md section 7.
#pragma once

#include <algorithm>
#include <bit>
#include <cstdint>
#include <limits>
#include <span>

#include "ts/core/image.hpp"

namespace ts::kernels::stereo {

/// Bytes of one ELAS descriptor.
inline constexpr int kDescBytes = 16;

/// 3x3 Sobel responses as libelas defines them (u8, 128 = zero gradient):
///   S(u) = I(u, v-1) + 2 I(u, v) + I(u, v+1);  du = sat(((S(u-1) - S(u+1)) >> 2) + 128)
///   T(u) = I(u, v-1) - I(u, v+1);              dv = sat(((T(u-1) + 2 T(u) + T(u+1)) >> 2) + 128)
/// (>> is an arithmetic shift; du is left minus right, the opposite of the usual sign.)
/// The one-pixel border is 128. Contract: all views 1 channel, same size (>= 3x3), any stride.
void sobel(ImageView<const std::uint8_t> image, ImageView<std::uint8_t> du, ImageView<std::uint8_t> dv);
void sobel_ref(ImageView<const std::uint8_t> image, ImageView<std::uint8_t> du, ImageView<std::uint8_t> dv);

/// 16-byte descriptor per pixel (desc: kDescBytes channels): du at (dv, du) offsets (-2,0) (-1,-2)
/// (-1,0) (-1,2) (0,-1) (0,0) (0,0) (0,1) (1,-2) (1,0) (1,2) (2,0), then dv at (-1,0) (0,-1) (0,1)
/// (1,0). Written for u in [3, w-4] and v in [3, h-4]; every other descriptor is 128 in all bytes
/// (neutral, zero texture): libelas leaves them uninitialised and reads them near the borders.
void descriptor(ImageView<const std::uint8_t> du, ImageView<const std::uint8_t> dv, ImageView<std::uint8_t> desc);
void descriptor_ref(ImageView<const std::uint8_t> du, ImageView<const std::uint8_t> dv, ImageView<std::uint8_t> desc);

/// Texture of a descriptor: sum of |byte - 128| over its 16 bytes.
[[nodiscard]] int descriptor_texture(const std::uint8_t* desc) noexcept;

/// The support-point cost of disparity d is the sum of the descriptor SADs at the four corners
/// (u +- 2, v +- 2): left[i] / right_at_u[i] point at corner i's descriptor in the left image and
/// at column u + du_i of the right image's row v + dv_i; disparity d addresses right_at_u[i] -
/// 16 d. Every addressed descriptor must be inside the caller's buffer.
/// The support-point decision over a run of disparities d0 + k (k in [0, count)): the smallest cost, the
/// second smallest (the smallest if it occurs twice) and the run index of the smallest, ties going
/// to the smallest disparity: the lowest index when `ascending_d` (index k <-> d = d0 + k), else
/// the highest (the right image's run, where index k <-> d = d_hi - k).
struct SupportBest {
  std::uint32_t best = 0xFFFFFFFFu;
  std::uint32_t second = 0xFFFFFFFFu;
  int index = -1;
};
[[nodiscard]] SupportBest support_best_run(const std::uint8_t* const left[4], const std::uint8_t* const right_at_u[4],
                                           int d0, int count, bool ascending_d) noexcept;
[[nodiscard]] SupportBest support_best_run_ref(const std::uint8_t* const left[4],
                                               const std::uint8_t* const right_at_u[4], int d0, int count,
                                               bool ascending_d) noexcept;

/// Lattice consistency support (libelas removeInconsistentSupportPoints, counted on the lattice as
/// it is before any removal): for every lattice point (x, y) with d = lattice(x, y) >= 0, the number
/// of points of the (2 radius + 1)^2 window around it (itself included) whose disparity d' >= 0 has
/// |d - d'| <= threshold; 0 where d < 0. `padded` is the lattice with a border of `radius` points
/// of -1 on every side (padded(x + radius, y + radius) = lattice(x, y)); count is w x h with
/// w = padded.width() - 2 radius, h = padded.height() - 2 radius. Contract: 0 <= radius <= 90,
/// disparities below 16384, one channel each. Throws std::invalid_argument otherwise.
void support_counts(ImageView<const std::int16_t> padded, int radius, int threshold, ImageView<std::int16_t> count);
void support_counts_ref(ImageView<const std::int16_t> padded, int radius, int threshold, ImageView<std::int16_t> count);

/// A pixel's plane prior as match_row reads it, 16 bits: d_plane << 1 | valid, with d_plane the
/// plane's disparity at the pixel (truncated towards zero, clamped to [-kPlaneClamp, kPlaneClamp])
/// and valid 1 when the plane's prior applies; kNoPlane where no triangle covers the pixel. The
/// clamp leaves every band and prior as the unclamped disparity gives them, since match_row's
/// disparities and band radius stay below 4096.
inline constexpr int kPlaneClamp = 16383;
inline constexpr std::int16_t kNoPlane = std::numeric_limits<std::int16_t>::min();
[[nodiscard]] constexpr std::int16_t plane_code(int d_plane, bool valid) noexcept {
  return static_cast<std::int16_t>(std::clamp(d_plane, -kPlaneClamp, kPlaneClamp) * 2 + (valid ? 1 : 0));
}
[[nodiscard]] constexpr int plane_disparity(std::int16_t code) noexcept { return code >> 1; }
[[nodiscard]] constexpr bool plane_valid(std::int16_t code) noexcept { return (code & 1) != 0; }

/// ELAS dense matching of pixels [u_begin, u_end) of row v. For each pixel u: skip it if it has no
/// triangle (plane_row[u] == kNoPlane) or its descriptor texture is below match_texture; d_plane and
/// the prior's validity come from plane_row[u] (plane_code); its candidate list is the grid cell
/// u / grid_size of the row (`cells`); d_limit = the largest disparity whose match column stays in
/// the image; the band is [max(d_plane - r, disp_min), min(d_plane + r, d_limit)]; candidates are
/// the cell's disparities (<= d_limit) first, then the band ascending (with `dense`: every
/// disparity in [disp_min, d_limit], no cells); cost = descriptor SAD, plus prior[|d - d_plane|]
/// for band candidates (dense: for candidates inside the band) when the plane is valid; the first
/// strict minimum below 10000 is written to out_row[u]. With sub_row set it receives the offset of
/// the parabola through the pure SADs at d-1, d, d+1 (clamped to +-0.5; 0 when not convex or at
/// the range ends). The SIMD paths evaluate up to 4 (SSE4), 8 (AVX2) or 16 (AVX-512) pixels of one
/// or two cells per group for each candidate disparity of the union of their lists (`pairs`), in
/// the same order per pixel: bit-exact. Without `pairs` (non-dense) they fall back to the reference.
/// One triangle of libelas's scan (which triangle covers each pixel): corners sorted by u, A =
/// (au, av), B = (bu, bv), slopes ac, ab, bc of the edges AC, AB, BC as libelas computes them,
/// columns [u_begin, u_end), and its plane d = pa u + pb v + pc (finite) with the prior's validity.
struct TriangleScan {
  float au = 0, av = 0, bu = 0, bv = 0, ac = 0, ab = 0, bc = 0;
  int u_begin = 0, u_end = 0;
  int v_begin = 0, v_end = 0;  ///< rows [v_begin, v_end) only (a bound the caller knows)
  float pa = 0, pb = 0, pc = 0;
  bool valid = false;
};
/// Scans the triangles in order (later ones overwrite earlier ones). For each: writes
/// plane_code((int)clamp((pa fu + pb fv) + pc, -kPlaneClamp, kPlaneClamp), valid) to map(u, v) for
/// u in [u_begin, u_end) and v in [v0, v1), with fu = (float)u, fv = (float)v,
/// v_ac = av + (fu - au) ac, v_other = fu < bu ? av + (fu - au) ab : bv + (fu - bu) bc,
/// v0 = max((int)min(v_ac, v_other), v_begin, 0), v1 = min((int)max(v_ac, v_other), v_end, map height)
/// (float arithmetic, no contraction). Contract: 0 <= u_begin, u_end <= map width, map height
/// at most 32767, 1 channel, and the map an Image's view (the SIMD paths may load and store back one vector past the
/// row's last pixel, into the padding).
void scan_triangles(std::span<const TriangleScan> tris, ImageView<std::int16_t> map) noexcept;
void scan_triangles_ref(std::span<const TriangleScan> tris, ImageView<std::int16_t> map) noexcept;

/// The candidate lists of two neighbouring grid cells merged, for groups of pixels that straddle
/// them: pairs + c pair_stride = [count, e...] with e = flags << kPairFlagShift | d, ascending in
/// d, flags bit 0 set when d is in cell c's list and bit 1 when it is in cell c + 1's (the last
/// cell is merged with an empty one). Contract: cells as in MatchRowArgs, disparities in [0,
/// 4096), pair_stride >= 1 + the longest union; throws std::invalid_argument otherwise.
/// (cell_lists_from_bits writes the same lists from the cells' disparity bitsets.)
inline constexpr int kPairFlagShift = 12;
void merge_cell_pairs(const std::int16_t* cells, int n_cells, int cell_stride, std::int16_t* pairs, int pair_stride);

/// A grid row's candidate lists read off per-cell disparity bitsets in one pass (how Elas builds
/// them): cell c's set is sets + c words, bit d % 64 of word d / 64 set when d is a candidate;
/// writes cells + c stride = [count, d ascending] and pairs + c stride = merge_cell_pairs of cells c
/// and c + 1 (the same lists). Contract: 1 <= words <= 64 (disparities below 4096) and stride
/// >= 1 + the most disparities two neighbouring sets hold together.
void cell_lists_from_bits(const std::uint64_t* sets, int n_cells, int words, std::int16_t* cells, std::int16_t* pairs,
                          int stride) noexcept;

struct MatchRowArgs {
  const std::uint8_t* own_row = nullptr;    ///< descriptors of the matched image's row (kDescBytes each)
  const std::uint8_t* other_row = nullptr;  ///< the same row of the other image
  int width = 0;
  int v = 0;
  int u_begin = 0, u_end = 0;
  int other_sign = 1;                       ///< +1: the other image is at u - d (left map); -1: at u + d (right map)
  const std::int16_t* plane_row = nullptr;  ///< plane_code of each pixel of the row (width entries)
  const std::int16_t* cells = nullptr;      ///< the grid row: cell c at cells + c cell_stride = [count, sorted d...]
  int cell_stride = 0;
  const std::int16_t* pairs = nullptr;  ///< merge_cell_pairs of the grid row (the SIMD paths; unused when dense)
  int pair_stride = 0;
  int grid_size = 1;                                ///< pixels per cell (> 0)
  int disp_min = 0, disp_max = 0, band_radius = 2;  ///< 0 <= disp_min <= disp_max < 4096, 0 <= band_radius < 4096
  const int* prior = nullptr;                       ///< prior[0..band_radius]
  int match_texture = 0;
  bool dense = false;
  float* out_row = nullptr;  ///< every pixel of [u_begin, u_end) written: its disparity or no_match
  float* sub_row = nullptr;  ///< the sub-pixel offset of each pixel that gets a disparity (others untouched)
  float no_match = -1.0f;    ///< written where a pixel gets no disparity
};
void match_row(const MatchRowArgs& a) noexcept;
void match_row_ref(const MatchRowArgs& a) noexcept;

/// Left/right consistency of one row (libelas): a left disparity d = left[u] >= 0 is kept only if
/// u2 = (int)(u - d) lies in [0, width) and right[u2] >= 0 and |right[u2] - d| <= threshold;
/// otherwise left[u] becomes `invalid`. Negative left values are left as they are.
void lr_check_row(float* left, const float* right, int width, float threshold, float invalid) noexcept;
void lr_check_row_ref(float* left, const float* right, int width, float threshold, float invalid) noexcept;

/// The output row: out[u] = src[u] + (refine ? off[u] : 0) where src[u] >= 0, else no_value, with
/// refine = raw != nullptr && raw[u] >= 0 && src[u] == raw[u] (the pixel's own match survived the
/// post-processing). Returns the number of pixels with src[u] >= 0.
int compose_row(const float* src, const float* raw, const float* off, float* out, int width, float no_value) noexcept;
int compose_row_ref(const float* src, const float* raw, const float* off, float* out, int width,
                    float no_value) noexcept;

/// ELAS gap interpolation down the columns of a disparity map (negative = invalid): in each
/// column, a run of 1..gap_width invalid pixels between two valid ones a (above) and b (below)
/// becomes (a + b) / 2 when |a - b| < 3, else min(a, b). With `extrapolate` instead (gap_width
/// unused): the pixels above a column's first valid pixel take its value, those below its last
/// valid pixel take that one; columns without a valid pixel stay as they are. 1 channel.
void interpolate_columns(ImageView<float> map, int gap_width, bool extrapolate);
void interpolate_columns_ref(ImageView<float> map, int gap_width, bool extrapolate);
/// The same along the rows (left = above, right = below).
void interpolate_rows(ImageView<float> map, int gap_width, bool extrapolate);
void interpolate_rows_ref(ImageView<float> map, int gap_width, bool extrapolate);

/// Neighbour bits of one disparity row for ELAS's small-segment removal (negative = invalid):
/// bit u of `valid` is row[u] >= 0; of `join_left`, that u > 0 and row[u] and row[u-1] are both
/// valid with |row[u] - row[u-1]| <= threshold; of `join_up`, the same against up[u] (the row
/// above; nullptr: no bits). Each mask holds (width + 63) / 64 words, bit u in word u / 64; bits
/// at and beyond width are 0.
/// First set (`set`) or clear bit at or after `from` in a row mask of `width` bits ((width + 63) /
/// 64 words, bit u in word u / 64), or width when there is none.
[[nodiscard]] inline int next_bit(const std::uint64_t* mask, int width, int from, bool set) noexcept {
  if (from >= width) {
    return width;
  }
  const int words = (width + 63) / 64;
  int k = from >> 6;
  const std::uint64_t flip = set ? 0 : ~std::uint64_t{0};
  std::uint64_t x = (mask[k] ^ flip) & (~std::uint64_t{0} << (from & 63));
  while (x == 0) {
    if (++k >= words) {
      return width;
    }
    x = mask[k] ^ flip;
  }
  return std::min(width, (k << 6) + std::countr_zero(x));
}

void segment_masks_row(const float* row, const float* up, int width, float threshold, std::uint64_t* valid,
                       std::uint64_t* join_left, std::uint64_t* join_up) noexcept;
void segment_masks_row_ref(const float* row, const float* up, int width, float threshold, std::uint64_t* valid,
                           std::uint64_t* join_left, std::uint64_t* join_up) noexcept;

/// One pass of the adaptive mean filter over a disparity map (negative = invalid): each valid
/// pixel becomes the mean of the valid pixels of the 8-tap window c-4..c+3 along rows
/// (`horizontal`) or columns, weighted by max(0, 4 - |d - d_c|) (libelas's intent); the window is
/// clipped at the border; invalid pixels are copied. src and dst: same size, 1 channel, distinct.
void adaptive_mean_pass(ImageView<const float> src, ImageView<float> dst, bool horizontal);
void adaptive_mean_pass_ref(ImageView<const float> src, ImageView<float> dst, bool horizontal);

/// One pass of the 7-tap median (c-3..c+3) over the valid pixels of the window; invalid pixels
/// are copied. Same contract as adaptive_mean_pass.
void median_pass(ImageView<const float> src, ImageView<float> dst, bool horizontal);
void median_pass_ref(ImageView<const float> src, ImageView<float> dst, bool horizontal);

}  // namespace ts::kernels::stereo
