// Software renderer of the bench scene for the rectified stereo endoscope: triangle meshes
// (phantom height field at 1 mm, platform plate, probe body with the KeyDot plate, instrument
// shaft) rasterised with a z-buffer in each view, perspective-correct attributes, a light on the
// endoscope tip (Lambert + Blinn-Phong specular highlights, which move between the two views as on
// wet tissue), inverse-square fall-off, vignetting, slight optical blur and sensor noise.
//
// Ground truth comes from the same z-buffer: depth (z in C) and label per pixel in both views,
// disparity f B / z and unit normals (in C) in the left view. Background pixels hold NaN depth and
// disparity. Noise is drawn from a table seeded once, offset per frame by a hash of (seed, frame),
// so the same seed and frame give bit-identical images on the same build.
#pragma once

#include <opencv2/core.hpp>

#include <cstdint>
#include <vector>

#include "ts/hal/mock/scene.hpp"

namespace ts::hal::mock {

struct RenderOptions {
  double noise_sigma = 2.0;  ///< grey levels, per channel
  double blur_sigma_px = 0.6;
  double vignetting = 0.35;  ///< relative fall-off at the image corners
  double ambient = 0.22;
  double specular = 0.45;
  double shininess = 60.0;  ///< Blinn-Phong exponent (rounded to an integer)
  double exposure = 0.9;
};

struct RenderedPair {
  cv::Mat left, right;                ///< CV_8UC3 (BGR)
  cv::Mat depth_left_m;               ///< CV_32F, NaN where nothing was hit
  cv::Mat depth_right_m;              ///< CV_32F
  cv::Mat disparity_left_px;          ///< CV_32F, f B / z
  cv::Mat normals_left;               ///< CV_32FC3, unit, in C
  cv::Mat labels_left, labels_right;  ///< CV_8U, Label values
};

struct RenderTimes {
  double raster_ms = 0.0, shade_ms = 0.0, post_ms = 0.0, total_ms = 0.0;
};

class StereoRenderer {
 public:
  StereoRenderer(const EndoscopeRig& rig, const Phantom& phantom, const ProbeModel& probe, RenderOptions options,
                 std::uint64_t seed);
  ~StereoRenderer();
  StereoRenderer(const StereoRenderer&) = delete;
  StereoRenderer& operator=(const StereoRenderer&) = delete;

  /// Renders both views of `scene` into `out` (allocated on first use, reused afterwards).
  void render(const SceneState& scene, std::uint64_t frame, RenderedPair& out);
  [[nodiscard]] const RenderTimes& times() const noexcept { return times_; }
  [[nodiscard]] const EndoscopeRig& rig() const noexcept { return rig_; }

  struct Vertex {
    Eigen::Vector3f p;  ///< in the mesh's frame
    Eigen::Vector3f n;
    float u, v;  ///< texture coordinates (tissue: [0,1]; plate: metres in M; others unused)
  };
  struct Mesh {
    std::vector<Vertex> vertices;
    std::vector<std::uint32_t> indices;  ///< triangles
    Label label = Label::background;
    /// Drawn only where nothing is drawn yet (the platform: the tissue on it is always nearer).
    bool fill_only = false;
  };

 private:
  struct GBuffer {
    cv::Mat z, nx, ny, nz, u, v;  ///< CV_32F
    cv::Mat label;                ///< CV_8U, one spare row below (the rasteriser's vector loads)
  };
  struct RowShader;
  void rasterise(const Mesh& mesh, const Pose& C_T_mesh, double view_x, GBuffer& g) const;
  /// Lights and colours both views, the left one's unit normals (facing the camera) on the way.
  void shade(cv::Mat& left, cv::Mat& right, cv::Mat& normals_left);
  void init_shader(const GBuffer& g, double view_x, cv::Mat& image, cv::Mat* normals, RowShader& s) const;
  void shade_row(RowShader& s, int y) const;
  void add_noise(cv::Mat& image, std::uint64_t key) const;

  EndoscopeRig rig_;
  const Phantom& phantom_;
  ProbeModel probe_;
  RenderOptions options_;
  std::uint64_t seed_;
  Mesh tissue_, platform_, body_, plate_, shaft_;
  cv::Mat platform_texture_;  ///< CV_8UC3
  cv::Mat texture_padded_;    ///< the phantom's texture, 2 pixels of border right and below
  cv::Mat platform_padded_;   ///< the cloth, likewise
  std::vector<std::int8_t> noise_table_;
  GBuffer g_left_, g_right_;
  std::vector<RowShader> shaders_;  ///< left, right (RowShader is defined with the renderer)
  cv::Mat blur_tmp_;
  RenderTimes times_;
};

}  // namespace ts::hal::mock
