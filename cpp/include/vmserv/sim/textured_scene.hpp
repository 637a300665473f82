#pragma once
/** \file textured_scene.hpp
 *  \brief What the two scene renderers (SceneRenderer, Scene3dRenderer) share: the look-up of a
 *  texture's corners by index, and render() returning the image.
 */
#include "vmserv/sim/scene_renderer.hpp"

#include <sstream>
#include <vector>

namespace vmserv {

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
