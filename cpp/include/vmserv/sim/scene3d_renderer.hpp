#pragma once
/** \file scene3d_renderer.hpp
 *  \brief A 3D scene: grey photographs on rectangles placed anywhere in space, rendered with a
 *  per-pixel depth test. Scenes that lie entirely on the floor z = 0 are rendered by
 *  SceneRenderer, bit for bit as it renders them.
 */
#include "vmserv/geometry/pose.hpp"
#include "vmserv/sim/scene_renderer.hpp"
#include "vmserv/types.hpp"

#include <array>
#include <cstdint>
#include <memory>
#include <mutex>
#include <vector>

#include <visp3/core/vpImage.h>

namespace vmserv {

/** \brief The outer world corners (top-left, top-right, bottom-right, bottom-left of the image
 *  file) of a \p width x \p height (metres) photograph placed at pose \p wMt.
 *
 *  Conventions (DESIGN.md): the photograph is centred on its frame's origin, its width along the
 *  frame's +x, its first pixel row toward +y, and it is seen from the +z side of its frame reading
 *  as in its file. Throws InvalidInput on a non-rigid pose or a non-positive or non-finite size. */
TextureCorners textureCornersFromPose(const Pose &wMt, double width, double height);

/** \brief Renders grey views of textured rectangles anywhere in space.
 *
 *  A texture is given by its outer corners (see TextureCorners); it is seen from the side toward
 *  which (bottom-left - top-left) x (top-right - top-left) points, reading as in its file; its back
 *  is not drawn. Nearer surfaces hide farther ones (a depth test per pixel); where two surfaces
 *  lie at the same depth (within a relative 1e-5), the one added later is seen, as on the floor.
 *
 *  When every texture lies on z = 0 facing +z (the floor scenes of SceneRenderer), render() is
 *  SceneRenderer::render() on the same textures: the images are bit-identical. Otherwise each
 *  texture is drawn by a loop over the pixels of its clipped projection: for a plane the pixel ->
 *  texel mapping is a homography and the inverse depth is affine in (u, v), so both are updated
 *  incrementally along a row; a pixel whose ray meets the plane behind the camera is skipped, as
 *  is a texture entirely behind it. Texels are interpolated bilinearly (texel centres at integer
 *  texel coordinates) and edges are antialiased over one texel with the same exact coverage as
 *  SceneRenderer's; a pixel takes a texture's depth (and its label) where that coverage is at
 *  least one half.
 *
 *  All methods may be called from several threads: they are serialized by an internal mutex.
 */
class Scene3dRenderer {
public:
  Scene3dRenderer();
  ~Scene3dRenderer();
  Scene3dRenderer(const Scene3dRenderer &) = delete;
  Scene3dRenderer &operator=(const Scene3dRenderer &) = delete;
  Scene3dRenderer(Scene3dRenderer &&) noexcept;
  Scene3dRenderer &operator=(Scene3dRenderer &&) noexcept;

  /** \brief Adds a grey texture (at least 2x2 texels) with its outer world corners.
   *  Throws InvalidInput unless the corners are finite and form a rectangle (relative tolerance
   *  1e-6) of non-zero size. \return the texture's index. */
  std::size_t addTexture(const vpImage<unsigned char> &image, const TextureCorners &cornersWorld);

  /** \brief Moves texture \p index to new outer world corners (same checks as addTexture()). The
   *  renderer then draws every view with the depth test (never SceneRenderer's path). */
  void setTextureCorners(std::size_t index, const TextureCorners &cornersWorld);
  /** \brief Hides (or shows again) texture \p index: a hidden texture is neither drawn nor
   *  labelled. */
  void setTextureHidden(std::size_t index, bool hidden);
  /** \brief The run's lighting, applied to every texture's texels (never to the background): a
   *  grey level I becomes 255 gain (I / 255)^gamma + bias, clipped to [0, 255] (a table of the 256
   *  levels, interpolated linearly between them). Throws InvalidInput unless gain >= 0, gamma > 0
   *  and bias are finite. (1, 0, 1) is no change. */
  void setLighting(double gain, double bias, double gamma);
  /** \brief A light falloff: a texel at world point p is multiplied by 1 + g.p (g per metre),
   *  clipped to [0.2, 2], after the lighting; the result clipped to 255. Zero is no change. */
  void setGradient(const Eigen::Vector3d &g);
  /** \brief True when a texture was moved or hidden, or a lighting or gradient is set: the views
   *  are then drawn with the depth test, floor scenes included. */
  bool conditioned() const { return m_moved || m_hiddenCount > 0 || m_lit || m_graded; }

  /** \brief The grey level where no texture is seen (default 128). */
  void setBackground(std::uint8_t level);
  std::uint8_t background() const { return m_background; }

  std::size_t textureCount() const { return m_textures.size(); }
  /** \brief The outer world corners given to addTexture() for texture \p index. */
  const TextureCorners &textureCorners(std::size_t index) const;
  /** \brief True when every texture lies on z = 0 facing +z: render() is then SceneRenderer's. */
  bool isPlanar() const { return m_planarCount == m_textures.size(); }
  /** \brief True when texture \p index is hidden (setTextureHidden()). */
  bool textureHidden(std::size_t index) const;

  /** \brief The grey image (cam.height x cam.width) seen by a camera at pose \p wMc (camera in
   *  world). Throws InvalidInput on a non-rigid pose or invalid intrinsics. */
  vpImage<unsigned char> render(const Pose &wMc, const CameraIntrinsics &cam) const;
  /** \brief As render(), writing into \p out (resized when needed). When \p labels is given it
   *  receives, per pixel, the index of the texture seen there (coverage at least one half), or -1
   *  where none is. */
  void render(const Pose &wMc, const CameraIntrinsics &cam, vpImage<unsigned char> &out,
              vpImage<int> *labels = nullptr) const;

  /** \brief Replicated texels added around each texture for the bilinear lookup. */
  static constexpr int kPadTexels = 2;

private:
  struct Texture;
  struct ViewRays;
  struct RowSpans;
  void renderDepthTested(const Pose &wMc, const CameraIntrinsics &cam, vpImage<unsigned char> &out,
                         vpImage<int> *labels) const;
  /** The rows a texture's projected outline \p poly covers in an image of \p H rows, and each
   *  row's span; false when it covers none. */
  static bool rowSpans(const std::vector<Eigen::Vector2d> &poly, int H, RowSpans &spans);
  /** Draws texture \p tex (index \p label, its plane at \p dist from the camera) over \p spans,
   *  depth-tested against m_inverseDepth. */
  void drawTexture(const Texture &tex, int label, double dist, const ViewRays &rays, const RowSpans &spans,
                   int W, vpImage<unsigned char> &out, vpImage<int> *labels) const;

  std::vector<std::unique_ptr<Texture>> m_textures;
  std::size_t m_planarCount = 0;
  SceneRenderer m_planar; // the same textures, while they all lie on the floor
  std::uint8_t m_background = 128;
  bool m_moved = false, m_lit = false, m_graded = false;
  std::size_t m_hiddenCount = 0;
  std::array<float, 256> m_lighting{}; // the lit grey level of each level
  Eigen::Vector3d m_gradient = Eigen::Vector3d::Zero();
  mutable std::unique_ptr<std::mutex> m_mutex;
  mutable std::vector<float> m_inverseDepth; // the depth buffer, 1/z per pixel (0: nothing)
  mutable vpImage<unsigned char> m_scratch;  // the image when only labels are asked of the floor
};

} // namespace vmserv
