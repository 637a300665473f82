#pragma once
/** \file scene_renderer.hpp
 *  \brief A planar scene: grey photographs stuck on the world plane z = 0, rendered for a camera
 *  pose wMc through ViSP's vpImageSimulator (bilinear interpolation).
 */
#include "vmserv/geometry/pose.hpp"
#include "vmserv/types.hpp"

#include <cstdint>
#include <memory>
#include <mutex>
#include <vector>

#include <visp3/core/vpImage.h>
#include <visp3/robot/vpImageSimulator.h>

namespace vmserv {

/** \brief The four world corners of a texture, one row a corner (x, y, z) in metres, in the order
 *  top-left, top-right, bottom-right, bottom-left of the image file. These are the outer corners of
 *  the image (texel edges, not texel centres): the image covers exactly this rectangle. */
using TextureCorners = Eigen::Matrix<double, 4, 3, Eigen::RowMajor>;

/** \brief Renders grey views of textures lying face up on the world plane z = 0.
 *
 *  Conventions (DESIGN.md): the camera looks along its +z axis; the plane is seen from z > 0.
 *  A texture is given by its outer corners; to be seen from above as it reads in its file (never
 *  mirrored), top-left -> top-right -> bottom-right -> bottom-left must turn clockwise seen from
 *  above (x to the right, y up); addTexture() rejects the mirrored order. Textures are composited
 *  in the order they were added (a later one covers an earlier one), over a uniform background.
 *  Pixel (u, v) = (column, row) samples the scene along the ray through u = px x + u0,
 *  v = py y + v0 (pixel centres at integer coordinates, as in ViSP).
 *
 *  Each texture is drawn by its own vpImageSimulator (grey, bilinear). Two details of that class
 *  are handled here: it maps the corners to the centres of the corner texels, and it leaves out
 *  the last row and column of a texture's bounding box (and of the image). The renderer therefore
 *  gives the simulator the texture grown by kPadTexels replicated texels on every side, renders
 *  into an image one pixel larger than asked, and composites each pixel with its exact coverage
 *  (the bilinear interpolation of 1 on the image's texels and 0 around them, at the point where
 *  the pixel's ray meets the plane). A texture's edges thus fall where its corners project,
 *  antialiased over one texel. Textures entirely behind the camera are skipped.
 *
 *  All methods may be called from several threads: render(), addTexture() and setBackground()
 *  are serialized by an internal mutex.
 */
class SceneRenderer {
public:
  SceneRenderer();
  ~SceneRenderer();
  SceneRenderer(const SceneRenderer &) = delete;
  SceneRenderer &operator=(const SceneRenderer &) = delete;
  SceneRenderer(SceneRenderer &&) noexcept;
  SceneRenderer &operator=(SceneRenderer &&) noexcept;

  /** \brief Adds a grey texture (at least 2x2 texels) with its outer world corners.
   *  Throws InvalidInput unless the corners are finite, on z = 0 (|z| <= 1e-9 m), form a rectangle
   *  (relative tolerance 1e-6) of non-zero size, and are in the non-mirrored order.
   *  \return the texture's index. */
  std::size_t addTexture(const vpImage<unsigned char> &image, const TextureCorners &cornersWorld);

  /** \brief The grey level where no texture is seen (default 128). */
  void setBackground(std::uint8_t level) {
    std::lock_guard<std::mutex> lock(*m_mutex);
    m_background = level;
  }
  std::uint8_t background() const { return m_background; }

  std::size_t textureCount() const { return m_textures.size(); }
  /** \brief The outer world corners given to addTexture() for texture \p index. */
  const TextureCorners &textureCorners(std::size_t index) const;

  /** \brief The grey image (cam.height x cam.width) seen by a camera at pose \p wMc (camera in
   *  world). Throws InvalidInput on a non-rigid pose or invalid intrinsics. */
  vpImage<unsigned char> render(const Pose &wMc, const CameraIntrinsics &cam) const;
  /** \brief As render(), writing into \p out (resized when needed). */
  void render(const Pose &wMc, const CameraIntrinsics &cam, vpImage<unsigned char> &out) const;

  /** \brief Transparent texels added around each texture (see the class description). */
  static constexpr unsigned int kPadTexels = 8;

private:
  struct Texture;
  std::vector<std::unique_ptr<Texture>> m_textures;
  std::uint8_t m_background = 128;
  mutable std::unique_ptr<std::mutex> m_mutex;
  mutable vpImage<unsigned char> m_scratch; // the simulators' output, one pixel larger
};

} // namespace vmserv
