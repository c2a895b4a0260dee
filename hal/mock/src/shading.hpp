// The renderer's per-pixel lighting (Lambert + Blinn-Phong with a point light, inverse-square
// fall-off, vignetting), one row at a time: a scalar reference and a Highway SIMD path that a test
// holds to the reference. Internal to hal/mock.
#pragma once

#include <cstdint>

namespace ts::hal::mock::detail {

struct LightRow {
  // G-buffer row: depth (z in the view's camera frame; +inf where nothing was hit) and the
  // interpolated (not yet unit) normal.
  const float* z;
  const float* nx;
  const float* ny;
  const float* nz;
  // The unit vector from the surface point to the camera is -(ray_x, ray_y, 1) normalised; the
  // gain is exposure (1 - vignetting r2 (2 - r2)), r2 = min(1, (ray_x^2 + ray_y^2) vignette_k):
  // computed per pixel, cheaper than reading them from tables.
  float exposure;
  float vignetting;  ///< relative fall-off at r2 = 1
  float vignette_k;  ///< f^2 / (squared half-diagonal in pixels)
  int width;
  float ray_y;     ///< (y - cy) / f of this row
  float x0, dx;    ///< ray_x of pixel x is x0 + x dx
  float light[3];  ///< light position in the view's camera frame
  float ambient;
  int shininess;      ///< Blinn-Phong exponent
  float ref_d2;       ///< squared distance at which the fall-off is 1
  float* diffuse;     ///< out: gain (ambient + (1 - ambient) n.l falloff)
  float* highlight;   ///< out: gain 255 (n.h)^k falloff (times the material's ks later)
  float* normal_out;  ///< out (optional, may be null): interleaved unit normal facing the camera
};

void light_row(const LightRow& r);
void light_row_ref(const LightRow& r);

/// One triangle over rows [y0, y1] and columns [x0, x1]: barycentric weights
/// w_i = A_i x + B_i y + C_i (i = 0, 1; w2 = 1 - w0 - w1); a pixel is covered when all three are
/// >= 0 and its depth 1 / (w . iz) is nearer than z (and, when fill_only, its label is 0). Covered
/// pixels receive z, the perspective-correct attributes z (w . k_a) with k_a = iz * a at the
/// vertices, and the label. Planes are row-major with `stride` elements per row and one spare row
/// after the last (vector loads may run past a row's end; the SIMD path rewrites the label bytes
/// it loaded unchanged where nothing is covered, so one thread per plane).
struct RasterTri {
  int x0, x1, y0, y1;
  float A0, B0, C0, A1, B1, C1;
  float iz[3];
  float k[5][3];  ///< nx, ny, nz, u, v times 1/z at the three vertices
  std::uint8_t label;
  bool fill_only;
  float* z;
  float* attr[5];
  std::uint8_t* labels;
  std::ptrdiff_t stride;
};

/// The columns of row y where all three weights can be >= 0 (one pixel of margin each side, the
/// per-pixel test decides); false when the row misses the triangle.
inline bool row_span(const RasterTri& t, int y, int& xs, int& xe) {
  const auto fy = static_cast<float>(y);
  float lo = static_cast<float>(t.x0), hi = static_cast<float>(t.x1);
  const float A[3] = {t.A0, t.A1, -t.A0 - t.A1};
  const float R[3] = {t.B0 * fy + t.C0, t.B1 * fy + t.C1, 1.0f - (t.B0 + t.B1) * fy - (t.C0 + t.C1)};
  for (int i = 0; i < 3; ++i) {
    if (A[i] > 0.0f) {
      lo = lo > -R[i] / A[i] ? lo : -R[i] / A[i];
    } else if (A[i] < 0.0f) {
      hi = hi < -R[i] / A[i] ? hi : -R[i] / A[i];
    } else if (R[i] < 0.0f) {
      return false;
    }
  }
  if (lo > hi) {
    return false;
  }
  xs = static_cast<int>(lo) - 1;  // truncation then margin covers ceil(lo) - 1
  xs = xs < t.x0 ? t.x0 : xs;
  xe = static_cast<int>(hi) + 1;
  xe = xe > t.x1 ? t.x1 : xe;
  return xs <= xe;
}

/// Colours a row by material (labels as hal::mock::Label): tissue and platform from their textures
/// (8-bit BGR, padded by at least 2 pixels right and below) sampled bilinearly, tissue at
/// (u tw, v th) clamped to the texture, the platform's cloth repeating every 1 / repeat metres;
/// probe and shaft with constant albedo; out = albedo diffuse + ks highlight, rounded and
/// saturated; background pixels get `background`. Marker pixels are left to the caller (their
/// colour is a function of the plate coordinates). Writes pixels [0, width) except markers.
struct ColourRow {
  const std::uint8_t* labels;
  const float* u;
  const float* v;
  const float* diffuse;
  const float* highlight;
  const std::uint8_t* tissue_texture;
  std::ptrdiff_t tissue_step;  ///< bytes per texture row
  float tw, th;                ///< texture width and height minus one
  float tissue_ks;
  const std::uint8_t* platform_texture;
  std::ptrdiff_t platform_step;
  float pw, ph;
  float platform_repeat;  ///< repetitions per metre
  float platform_ks;
  float probe_albedo[3], probe_ks;
  float shaft_albedo[3], shaft_ks;
  std::uint8_t background;
  int width;
  std::uint8_t* out;
};
void colour_row(const ColourRow& r);
void colour_row_ref(const ColourRow& r);

/// The KeyDot plate's pixels of a row (label `marker`): white with black circles of `radius` on
/// the asymmetric lattice ((2j + i % 2) spacing, i spacing), i < rows, j < cols, in plate
/// coordinates (u, v) in metres; the coverage of the nearest circle is anti-aliased over the
/// pixel's footprint z / f; grey = albedo diffuse + 0.12 highlight, rounded and saturated, in all
/// three channels. Other pixels are left alone. Writes within [x0, x1) only.
struct MarkerRow {
  const std::uint8_t* labels;
  const float* u;
  const float* v;
  const float* z;
  const float* diffuse;
  const float* highlight;
  float spacing, radius, inv_f;
  int rows, cols;
  int x0, x1;
  std::uint8_t marker_label;
  std::uint8_t* out;  ///< BGR row
};
void marker_row(const MarkerRow& r);
void marker_row_ref(const MarkerRow& r);

/// Ground truth of a row: where the left label is 0 (nothing hit) the left depth, disparity and
/// normal are NaN, else depth z, disparity fb / z; the right depth is z where finite, else NaN.
struct TruthRow {
  const float* z_left;
  const float* z_right;
  const std::uint8_t* labels_left;
  float fb;  ///< f B, pixel metres
  int width;
  float* depth_left;
  float* depth_right;
  float* disparity;
  float* normals;  ///< interleaved xyz, already written by the lighting
};
void truth_row(const TruthRow& r);
void truth_row_ref(const TruthRow& r);

/// Adds signed noise to n bytes with saturation.
void add_noise_bytes(std::uint8_t* p, const std::int8_t* noise, std::size_t n);

void raster_triangle(const RasterTri& t);
void raster_triangle_ref(const RasterTri& t);

}  // namespace ts::hal::mock::detail
