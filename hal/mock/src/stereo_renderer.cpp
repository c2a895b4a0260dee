#include "ts/hal/mock/stereo_renderer.hpp"

#include "shading.hpp"

#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <functional>
#include <limits>
#include <random>

namespace ts::hal::mock {
namespace {

using Clock = std::chrono::steady_clock;
double ms_since(Clock::time_point t0) { return std::chrono::duration<double, std::milli>(Clock::now() - t0).count(); }

constexpr float kNear = 0.005f;  // triangles closer than 5 mm are not drawn
constexpr float kInf = std::numeric_limits<float>::infinity();

std::uint64_t mix(std::uint64_t x) {
  x ^= x >> 30;
  x *= 0xbf58476d1ce4e5b9ULL;
  x ^= x >> 27;
  x *= 0x94d049bb133111ebULL;
  x ^= x >> 31;
  return x;
}

using Mesh = StereoRenderer::Mesh;
using Vertex = StereoRenderer::Vertex;

void add_quad(Mesh& m, std::uint32_t a, std::uint32_t b, std::uint32_t c, std::uint32_t d) {
  m.indices.insert(m.indices.end(), {a, b, c, a, c, d});
}

Mesh grid_mesh(Label label, double x0, double x1, double y0, double y1, int nx, int ny,
               const std::function<Vertex(double, double)>& make) {
  Mesh m;
  m.label = label;
  for (int j = 0; j < ny; ++j) {
    for (int i = 0; i < nx; ++i) {
      const double x = x0 + (x1 - x0) * i / (nx - 1), y = y0 + (y1 - y0) * j / (ny - 1);
      m.vertices.push_back(make(x, y));
    }
  }
  // Along a row of quads, every fourth quad's first triangles, then the next quads', then the
  // second triangles likewise: consecutive triangles lie four quads apart, so the rasteriser's
  // z-buffer loads do not wait on the previous triangle's stores to the same pixels (a store
  // that cannot be forwarded to the load). Rows of quads stay in order (the z-buffer's locality).
  constexpr int kStride = 4;
  const auto w = static_cast<std::uint32_t>(nx);
  for (int j = 0; j + 1 < ny; ++j) {
    for (int half = 0; half < 2; ++half) {
      for (int phase = 0; phase < kStride; ++phase) {
        for (int i = phase; i + 1 < nx; i += kStride) {
          const auto a = static_cast<std::uint32_t>(j * nx + i);
          if (half == 0) {
            m.indices.insert(m.indices.end(), {a, a + 1, a + 1 + w});
          } else {
            m.indices.insert(m.indices.end(), {a, a + 1 + w, a + w});
          }
        }
      }
    }
  }
  return m;
}

Vertex vertex(const Vec3& p, const Vec3& n, double u = 0.0, double v = 0.0) {
  return {p.cast<float>(), n.cast<float>(), static_cast<float>(u), static_cast<float>(v)};
}

/// A box face list without the top (z = z1) face: the plate covers it.
Mesh box_mesh(double x0, double x1, double y0, double y1, double z0, double z1) {
  Mesh m;
  m.label = Label::probe;
  auto face = [&](const Vec3& a, const Vec3& b, const Vec3& c, const Vec3& d, const Vec3& n) {
    const auto base = static_cast<std::uint32_t>(m.vertices.size());
    for (const Vec3& p : {a, b, c, d}) {
      m.vertices.push_back(vertex(p, n));
    }
    add_quad(m, base, base + 1, base + 2, base + 3);
  };
  face({x0, y0, z0}, {x1, y0, z0}, {x1, y1, z0}, {x0, y1, z0}, -Vec3::UnitZ());
  face({x0, y0, z0}, {x1, y0, z0}, {x1, y0, z1}, {x0, y0, z1}, -Vec3::UnitY());
  face({x0, y1, z0}, {x1, y1, z0}, {x1, y1, z1}, {x0, y1, z1}, Vec3::UnitY());
  face({x0, y0, z0}, {x0, y1, z0}, {x0, y1, z1}, {x0, y0, z1}, -Vec3::UnitX());
  face({x1, y0, z0}, {x1, y1, z0}, {x1, y1, z1}, {x1, y0, z1}, Vec3::UnitX());
  return m;
}

/// An open cylinder in rings every 5 mm, so the part behind the near plane can be dropped alone.
Mesh cylinder_mesh(const Vec3& origin, const Vec3& dir, double radius, double length, int segments) {
  Mesh m;
  m.label = Label::shaft;
  const Vec3 a = dir.normalized();
  const Vec3 u = a.unitOrthogonal(), w = a.cross(u);
  const int rings = std::max(2, static_cast<int>(std::ceil(length / 0.005)) + 1);
  for (int r = 0; r < rings; ++r) {
    const double s = length * r / (rings - 1);
    for (int k = 0; k <= segments; ++k) {
      const double phi = 2.0 * kPi * k / segments;
      const Vec3 n = std::cos(phi) * u + std::sin(phi) * w;
      m.vertices.push_back(vertex(origin + radius * n + s * a, n));
    }
  }
  const auto per_ring = static_cast<std::uint32_t>(segments + 1);
  for (int r = 0; r + 1 < rings; ++r) {
    for (int k = 0; k < segments; ++k) {
      const auto b = static_cast<std::uint32_t>(r) * per_ring + static_cast<std::uint32_t>(k);
      add_quad(m, b, b + 1, b + 1 + per_ring, b + per_ring);
    }
  }
  return m;
}

}  // namespace

/// One view's lighting and colouring state, a row at a time.
struct StereoRenderer::RowShader {
  const GBuffer* g = nullptr;
  cv::Mat* image = nullptr;
  cv::Mat* normals = nullptr;
  std::vector<float> diffuse, highlight;
  detail::LightRow light{};
  detail::ColourRow colour{};
  detail::MarkerRow marker{};
};

StereoRenderer::StereoRenderer(const EndoscopeRig& rig, const Phantom& phantom, const ProbeModel& probe,
                               RenderOptions options, std::uint64_t seed)
    : rig_(rig), phantom_(phantom), probe_(probe), options_(options), seed_(seed) {
  const auto& sh = phantom_.shape();
  const int nx = static_cast<int>(std::lround(sh.width_m / 0.001)) + 1;
  const int ny = static_cast<int>(std::lround(sh.depth_m / 0.001)) + 1;
  tissue_ = grid_mesh(Label::tissue, -0.5 * sh.width_m, 0.5 * sh.width_m, -0.5 * sh.depth_m, 0.5 * sh.depth_m, nx, ny,
                      [&](double x, double y) {
                        return vertex(phantom_.point(x, y), phantom_.normal(x, y), x / sh.width_m + 0.5,
                                      y / sh.depth_m + 0.5);
                      });
  platform_ = grid_mesh(Label::platform, -0.12, 0.12, -0.10, 0.10, 9, 9,
                        [](double x, double y) { return vertex(Vec3(x, y, -0.002), Vec3::UnitZ(), x, y); });
  const auto pl = probe_.marker.plate();
  plate_ = grid_mesh(Label::marker, pl[0], pl[1], pl[2], pl[3], 4, 2,
                     [](double x, double y) { return vertex(Vec3(x, y, 0.0), Vec3::UnitZ(), x, y); });
  body_ = box_mesh(pl[0], pl[1], pl[2], pl[3], -probe_.body_height_m, 0.0);
  shaft_ =
      cylinder_mesh(probe_.shaft_origin_M, probe_.shaft_direction_M, probe_.shaft_radius_m, probe_.shaft_length_m, 24);

  // The platform's cloth: seeded value noise, smoothed, dark green-grey (tiles every 50 mm).
  std::mt19937_64 rng(seed ^ 0x5eedc10d);
  cv::Mat cloth(256, 256, CV_8UC1);
  for (int y = 0; y < cloth.rows; ++y) {
    for (int x = 0; x < cloth.cols; ++x) {
      cloth.at<std::uint8_t>(y, x) = static_cast<std::uint8_t>(rng() % 256);
    }
  }
  cv::GaussianBlur(cloth, cloth, cv::Size(0, 0), 1.5, 1.5, cv::BORDER_REFLECT);
  cv::normalize(cloth, cloth, 0, 255, cv::NORM_MINMAX);
  std::vector<cv::Mat> ch = {cloth * 0.25 + 20, cloth * 0.35 + 28, cloth * 0.30 + 24};
  cv::merge(ch, platform_texture_);

  // The texture with two replicated pixels right and below: the vector gathers read 8 bytes from
  // the left-hand taps (4 from the right-hand ones on the scalar target) of both rows.
  cv::copyMakeBorder(phantom_.texture(), texture_padded_, 0, 2, 0, 2, cv::BORDER_REPLICATE);
  cv::copyMakeBorder(platform_texture_, platform_padded_, 0, 2, 0, 2, cv::BORDER_REPLICATE);

  // Sensor noise table: N(0, sigma) rounded to grey levels.
  noise_table_.resize(std::size_t{1} << 21);
  std::mt19937_64 nrng(mix(seed) ^ 0xA11CE);
  std::normal_distribution<double> normal(0.0, options_.noise_sigma);
  for (auto& v : noise_table_) {
    v = static_cast<std::int8_t>(std::clamp(std::lround(normal(nrng)), -100L, 100L));
  }
  for (GBuffer* g : {&g_left_, &g_right_}) {
    // One spare row under each plane: the SIMD rasteriser's vector loads may run past a row's end.
    for (cv::Mat* m : {&g->z, &g->nx, &g->ny, &g->nz, &g->u, &g->v}) {
      *m = cv::Mat(cv::Mat::zeros(rig_.height_px + 1, rig_.width_px, CV_32F)).rowRange(0, rig_.height_px);
    }
    g->label = cv::Mat(cv::Mat::zeros(rig_.height_px + 1, rig_.width_px, CV_8U)).rowRange(0, rig_.height_px);
  }
  shaders_.resize(2);
}

StereoRenderer::~StereoRenderer() = default;

void StereoRenderer::rasterise(const Mesh& mesh, const Pose& C_T_mesh, double view_x, GBuffer& g) const {
  const Eigen::Matrix3f R = C_T_mesh.linear().cast<float>();
  const Eigen::Vector3f t = (C_T_mesh.translation() - Vec3(view_x, 0.0, 0.0)).cast<float>();
  const float f = rig_.camera.f_px, cx = rig_.camera.cx, cy = rig_.camera.cy;
  const int W = rig_.width_px, H = rig_.height_px;
  struct Projected {
    float x = 0, y = 0, iz = 0;  // screen position, 1/z
    Eigen::Vector3f n;
    float u = 0, v = 0;
  };
  std::vector<Projected> pv(mesh.vertices.size());
  for (std::size_t i = 0; i < mesh.vertices.size(); ++i) {
    const Vertex& vx = mesh.vertices[i];
    const Eigen::Vector3f p = R * vx.p + t;
    Projected& q = pv[i];
    q.iz = p.z() > kNear ? 1.0f / p.z() : -1.0f;
    q.x = f * p.x() * q.iz + cx;
    q.y = f * p.y() * q.iz + cy;
    q.n = R * vx.n;
    q.u = vx.u;
    q.v = vx.v;
  }
  const auto label = static_cast<std::uint8_t>(mesh.label);
  const bool fill_only = mesh.fill_only;
  for (std::size_t k = 0; k + 2 < mesh.indices.size(); k += 3) {
    const Projected& a = pv[mesh.indices[k]];
    const Projected& b = pv[mesh.indices[k + 1]];
    const Projected& c = pv[mesh.indices[k + 2]];
    if (a.iz <= 0.0f || b.iz <= 0.0f || c.iz <= 0.0f) {
      continue;
    }
    const float area = (b.x - a.x) * (c.y - a.y) - (b.y - a.y) * (c.x - a.x);
    if (std::abs(area) < 1e-12f) {
      continue;
    }
    const int x0 = std::max(0, static_cast<int>(std::ceil(std::min({a.x, b.x, c.x}))));
    const int x1 = std::min(W - 1, static_cast<int>(std::floor(std::max({a.x, b.x, c.x}))));
    const int y0 = std::max(0, static_cast<int>(std::ceil(std::min({a.y, b.y, c.y}))));
    const int y1 = std::min(H - 1, static_cast<int>(std::floor(std::max({a.y, b.y, c.y}))));
    if (x0 > x1 || y0 > y1) {
      continue;
    }
    const float inv_area = 1.0f / area;
    // Barycentric weights as affine functions of (x, y): w_i = A_i x + B_i y + C_i.
    const float A0 = (b.y - c.y) * inv_area, B0 = (c.x - b.x) * inv_area;
    const float C0 = (b.x * c.y - c.x * b.y) * inv_area;
    const float A1 = (c.y - a.y) * inv_area, B1 = (a.x - c.x) * inv_area;
    const float C1 = (c.x * a.y - a.x * c.y) * inv_area;
    // Attributes divided by z, interpolated affinely in screen space.
    detail::RasterTri tri{};
    tri.x0 = x0;
    tri.x1 = x1;
    tri.y0 = y0;
    tri.y1 = y1;
    tri.A0 = A0;
    tri.B0 = B0;
    tri.C0 = C0;
    tri.A1 = A1;
    tri.B1 = B1;
    tri.C1 = C1;
    const Projected* corners[3] = {&a, &b, &c};
    for (int i = 0; i < 3; ++i) {
      const Projected& q = *corners[i];
      tri.iz[i] = q.iz;
      const float attrs[5] = {q.n.x(), q.n.y(), q.n.z(), q.u, q.v};
      for (int m = 0; m < 5; ++m) {
        tri.k[m][i] = attrs[m] * q.iz;
      }
    }
    tri.label = label;
    tri.fill_only = fill_only;
    tri.z = g.z.ptr<float>(0);
    tri.attr[0] = g.nx.ptr<float>(0);
    tri.attr[1] = g.ny.ptr<float>(0);
    tri.attr[2] = g.nz.ptr<float>(0);
    tri.attr[3] = g.u.ptr<float>(0);
    tri.attr[4] = g.v.ptr<float>(0);
    tri.labels = g.label.ptr<std::uint8_t>(0);
    tri.stride = W;
    detail::raster_triangle(tri);
  }
}

void StereoRenderer::init_shader(const GBuffer& g, double view_x, cv::Mat& image, cv::Mat* normals,
                                 RowShader& s) const {
  const float f = rig_.camera.f_px, cx = rig_.camera.cx;
  const float inv_f = 1.0f / f;
  const int W = rig_.width_px;
  s.g = &g;
  s.image = &image;
  s.normals = normals;
  s.diffuse.resize(static_cast<std::size_t>(W));
  s.highlight.resize(static_cast<std::size_t>(W));
  detail::LightRow& r = s.light;
  r.width = W;
  r.x0 = -cx * inv_f;
  r.dx = inv_f;
  // The light sits on the endoscope tip between the two lenses.
  r.light[0] = static_cast<float>(0.5 * static_cast<double>(rig_.camera.baseline_m) - view_x);
  r.light[1] = r.light[2] = 0.0f;
  r.ambient = static_cast<float>(options_.ambient);
  r.shininess = std::max(1, static_cast<int>(std::lround(options_.shininess)));
  r.ref_d2 = 0.068f * 0.068f;
  // Vignetting: smooth radial gain, 1 at the centre, 1 - vignetting at the corners.
  const double half_diagonal2 = 0.25 * (static_cast<double>(rig_.width_px) * rig_.width_px +
                                        static_cast<double>(rig_.height_px) * rig_.height_px);
  r.exposure = static_cast<float>(options_.exposure);
  r.vignetting = static_cast<float>(options_.vignetting);
  r.vignette_k = static_cast<float>(static_cast<double>(f) * static_cast<double>(f) / half_diagonal2);
  r.diffuse = s.diffuse.data();
  r.highlight = s.highlight.data();
  const cv::Mat& tex = phantom_.texture();
  detail::ColourRow& colour = s.colour;
  colour.diffuse = s.diffuse.data();
  colour.highlight = s.highlight.data();
  colour.tissue_texture = texture_padded_.ptr<std::uint8_t>(0);
  colour.tissue_step = static_cast<std::ptrdiff_t>(texture_padded_.step);
  colour.tw = static_cast<float>(tex.cols - 1);
  colour.th = static_cast<float>(tex.rows - 1);
  colour.tissue_ks = static_cast<float>(options_.specular);
  colour.platform_texture = platform_padded_.ptr<std::uint8_t>(0);
  colour.platform_step = static_cast<std::ptrdiff_t>(platform_padded_.step);
  colour.pw = static_cast<float>(platform_texture_.cols - 1);
  colour.ph = static_cast<float>(platform_texture_.rows - 1);
  colour.platform_repeat = 20.0f;  // the cloth repeats every 50 mm
  colour.platform_ks = 0.05f;
  colour.probe_albedo[0] = 175.0f;
  colour.probe_albedo[1] = 170.0f;
  colour.probe_albedo[2] = 160.0f;
  colour.probe_ks = 0.3f;
  colour.shaft_albedo[0] = 62.0f;
  colour.shaft_albedo[1] = 60.0f;
  colour.shaft_albedo[2] = 58.0f;
  colour.shaft_ks = 0.9f;
  colour.background = 6;
  colour.width = W;
  const KeyDot& kd = probe_.marker;
  detail::MarkerRow& m = s.marker;
  m.diffuse = s.diffuse.data();
  m.highlight = s.highlight.data();
  m.spacing = static_cast<float>(kd.spacing_m);
  m.radius = static_cast<float>(kd.radius_m);
  m.inv_f = inv_f;
  m.rows = KeyDot::kRows;
  m.cols = KeyDot::kCols;
  m.marker_label = static_cast<std::uint8_t>(Label::marker);
}

void StereoRenderer::shade_row(RowShader& s, int y) const {
  const float inv_f = 1.0f / rig_.camera.f_px, cy = rig_.camera.cy;
  const int W = rig_.width_px;
  const GBuffer& g = *s.g;
  const float* zr = g.z.ptr<float>(y);
  const float* ur = g.u.ptr<float>(y);
  const float* vr = g.v.ptr<float>(y);
  const std::uint8_t* lr = g.label.ptr<std::uint8_t>(y);
  detail::LightRow& r = s.light;
  r.z = zr;
  r.nx = g.nx.ptr<float>(y);
  r.ny = g.ny.ptr<float>(y);
  r.nz = g.nz.ptr<float>(y);
  r.ray_y = (static_cast<float>(y) - cy) * inv_f;
  r.normal_out = s.normals != nullptr ? s.normals->ptr<float>(y) : nullptr;
  detail::light_row(r);
  std::uint8_t* out = s.image->ptr<std::uint8_t>(y);
  detail::ColourRow& colour = s.colour;
  colour.labels = lr;
  colour.u = ur;
  colour.v = vr;
  colour.out = out;
  detail::colour_row(colour);
  // The KeyDot plate: white with black circles, from the distance to the nearest circle centre,
  // anti-aliased over one pixel's footprint.
  const auto* first = static_cast<const std::uint8_t*>(std::memchr(lr, static_cast<int>(Label::marker), W));
  if (first == nullptr) {
    return;
  }
  int x1 = W;
  while (lr[x1 - 1] != static_cast<std::uint8_t>(Label::marker)) {
    --x1;
  }
  detail::MarkerRow& m = s.marker;
  m.labels = lr;
  m.u = ur;
  m.v = vr;
  m.z = zr;
  m.x0 = static_cast<int>(first - lr);
  m.x1 = x1;
  m.out = out;
  detail::marker_row(m);
}

void StereoRenderer::shade(cv::Mat& left, cv::Mat& right, cv::Mat& normals_left) {
  init_shader(g_left_, 0.0, left, &normals_left, shaders_[0]);
  init_shader(g_right_, static_cast<double>(rig_.camera.baseline_m), right, nullptr, shaders_[1]);
  // Row by row in both views: a row of the right view reads nearly the same texture lines as the
  // same row of the left one, so they are still cached (one view after the other, the G-buffer
  // streams push the texture out between its reads).
  for (int y = 0; y < rig_.height_px; ++y) {
    shade_row(shaders_[0], y);
    shade_row(shaders_[1], y);
  }
}

void StereoRenderer::add_noise(cv::Mat& image, std::uint64_t key) const {
  // The image is continuous (created here); the noise is a run of the table from a seeded offset,
  // wrapping around its end.
  const std::size_t n = image.total() * image.elemSize();
  const std::size_t size = noise_table_.size();
  std::size_t k = mix(key) & (size - 1);
  std::uint8_t* p = image.ptr<std::uint8_t>(0);
  for (std::size_t done = 0; done < n;) {
    const std::size_t run = std::min(n - done, size - k);
    detail::add_noise_bytes(p + done, noise_table_.data() + k, run);
    done += run;
    k = 0;
  }
}

void StereoRenderer::render(const SceneState& scene, std::uint64_t frame, RenderedPair& out) {
  const auto t0 = Clock::now();
  const int W = rig_.width_px, H = rig_.height_px;
  for (cv::Mat* m : {&out.left, &out.right}) {
    m->create(H, W, CV_8UC3);
  }
  const std::array<double, 2> view_x{0.0, static_cast<double>(rig_.camera.baseline_m)};
  std::array<GBuffer*, 2> gs{&g_left_, &g_right_};
  for (int v = 0; v < 2; ++v) {
    GBuffer& g = *gs[static_cast<std::size_t>(v)];
    g.z.setTo(static_cast<double>(kInf));
    g.label.setTo(0);
    // Front to back: the tissue behind the probe fails the depth test instead of writing its
    // attributes there first; the platform last, where nothing else is.
    if (scene.probe_visible) {
      rasterise(body_, scene.C_T_M, view_x[static_cast<std::size_t>(v)], g);
      rasterise(plate_, scene.C_T_M, view_x[static_cast<std::size_t>(v)], g);
      rasterise(shaft_, scene.C_T_M, view_x[static_cast<std::size_t>(v)], g);
    }
    rasterise(tissue_, scene.C_T_T, view_x[static_cast<std::size_t>(v)], g);
    rasterise(platform_, scene.C_T_T, view_x[static_cast<std::size_t>(v)], g);
  }
  const auto t1 = Clock::now();
  times_.raster_ms = std::chrono::duration<double, std::milli>(t1 - t0).count();
  out.normals_left.create(H, W, CV_32FC3);
  shade(out.left, out.right, out.normals_left);
  const auto t2 = Clock::now();
  times_.shade_ms = std::chrono::duration<double, std::milli>(t2 - t1).count();

  // Optics blur, then sensor noise (independent per view and frame).
  if (options_.blur_sigma_px > 0.0) {
    for (cv::Mat* m : {&out.left, &out.right}) {
      cv::GaussianBlur(*m, blur_tmp_, cv::Size(3, 3), options_.blur_sigma_px, options_.blur_sigma_px,
                       cv::BORDER_REPLICATE);
      cv::swap(*m, blur_tmp_);  // both stay allocated: no copy, no allocation after the first frame
    }
  }
  if (options_.noise_sigma > 0.0) {
    add_noise(out.left, seed_ * 0x9E3779B97F4A7C15ULL + 2 * frame);
    add_noise(out.right, seed_ * 0x9E3779B97F4A7C15ULL + 2 * frame + 1);
  }

  // Ground truth (the normals came out of the left view's lighting).
  out.depth_left_m.create(H, W, CV_32F);
  out.depth_right_m.create(H, W, CV_32F);
  out.disparity_left_px.create(H, W, CV_32F);
  g_left_.label.copyTo(out.labels_left);
  g_right_.label.copyTo(out.labels_right);
  detail::TruthRow truth{};
  truth.fb = rig_.camera.f_px * rig_.camera.baseline_m;
  truth.width = W;
  for (int y = 0; y < H; ++y) {
    truth.z_left = g_left_.z.ptr<float>(y);
    truth.z_right = g_right_.z.ptr<float>(y);
    truth.labels_left = g_left_.label.ptr<std::uint8_t>(y);
    truth.depth_left = out.depth_left_m.ptr<float>(y);
    truth.depth_right = out.depth_right_m.ptr<float>(y);
    truth.disparity = out.disparity_left_px.ptr<float>(y);
    truth.normals = out.normals_left.ptr<float>(y);
    detail::truth_row(truth);
  }
  times_.post_ms = ms_since(t2);
  times_.total_ms = ms_since(t0);
}

}  // namespace ts::hal::mock
