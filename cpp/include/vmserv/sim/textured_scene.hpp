#pragma once
/** \file textured_scene.hpp
 *  \brief What the two scene renderers (SceneRenderer, Scene3dRenderer) share: the look-up of a
 *  texture's corners by index, a texture's texel frame and its antialiased coverage, and render()
 *  returning the image.
 */
#include "vmserv/sim/scene_renderer.hpp"

#include <algorithm>
#include <sstream>
#include <vector>

namespace vmserv {

/** \brief Where a point P of a texture's plane falls among its texels: column
 *  c = (P - tl).Eu - 1/2, row r = (P - tl).Ev - 1/2, so that texel (r, c) of the image (w x h
 *  texels) has its centre at integer (r, c). */
struct TexelFrame {
  Eigen::Vector3d tl, Eu, Ev;
  double w = 0.0, h = 0.0; // texels
};

/** \brief The coverage of a pixel whose ray meets the plane at texel coordinates (c, r): the
 *  bilinear interpolation of 1 on the image's w x h texels and 0 around them (the edges
 *  antialiased over one texel). */
inline double texelCoverage(double c, double r, double w, double h) {
  const double fc = std::min(std::clamp(c + 1.0, 0.0, 1.0), std::clamp(w - c, 0.0, 1.0));
  const double fr = std::min(std::clamp(r + 1.0, 0.0, 1.0), std::clamp(h - r, 0.0, 1.0));
  return fc * fr;
}

/** \brief The corners of texture \p index among \p textures (pointers to textures holding their
 *  corners). Throws InvalidInput naming the index when there is no such texture. */
template <class TexturePointer>
const TextureCorners &textureCornersAt(const std::vector<TexturePointer> &textures, std::size_t index) {
  if (index >= textures.size()) {
    std::ostringstream os;
    os << "index: texture " << index << " does not exist (" << textures.size() << " textures)";
    throw InvalidInput(os.str());
  }
  return textures[index]->corners;
}

/** \brief The image \p renderer renders into a buffer (render(wMc, cam, out)), returned. */
template <class Renderer>
vpImage<unsigned char> renderedImage(const Renderer &renderer, const Pose &wMc, const CameraIntrinsics &cam) {
  vpImage<unsigned char> out;
  renderer.render(wMc, cam, out);
  return out;
}

} // namespace vmserv
