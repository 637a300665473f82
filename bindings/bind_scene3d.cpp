#include "bindings.hpp"
#include "convert.hpp"
#include "convert_image.hpp"

#include "vmserv/sim/scene3d_renderer.hpp"

#include <cstring>

namespace vmserv::bind {

namespace {
py::array_t<std::int32_t> fromLabels(const vpImage<int> &labels) {
  py::array_t<std::int32_t> out(
      {static_cast<py::ssize_t>(labels.getHeight()), static_cast<py::ssize_t>(labels.getWidth())});
  std::int32_t *dst = out.mutable_data();
  for (unsigned int k = 0; k < labels.getSize(); ++k)
    dst[k] = static_cast<std::int32_t>(labels.bitmap[k]);
  return out;
}

Pose checkedPose(const py::handle &obj, const std::string &name) {
  const Pose M = toFixed<4, 4>(obj, name);
  requireRigid(M, name);
  return M;
}
} // namespace

void bindScene3d(py::module_ &m) {
  m.def(
      "texture_corners_from_pose",
      [](ArrayLike wMt, double width, double height) {
        return Eigen::Matrix<double, 4, 3>(textureCornersFromPose(checkedPose(wMt, "wMt"), width, height));
      },
      py::arg("wMt"), py::arg("width"), py::arg("height"),
      "(4, 3) outer world corners (top-left, top-right, bottom-right, bottom-left of the image "
      "file) of a width x height [m] photograph at pose wMt (4x4): centred on the frame's origin, "
      "width along +x, first pixel row toward +y, seen from +z. Raises ValueError for a pose that "
      "is not rigid or a size that is not positive.");

  py::class_<Scene3dRenderer>(
      m, "Scene3dRenderer",
      "Grey photographs on rectangles anywhere in space, rendered with a per-pixel depth test "
      "(bilinear). Scenes lying entirely on z = 0 facing +z are rendered by SceneRenderer, "
      "bit-identically.")
      .def(py::init<>(), "An empty scene (background grey level 128).")
      .def(
          "add_texture",
          [](Scene3dRenderer &r, ArrayLike image, ArrayLike corners) {
            const vpImage<unsigned char> img = toGreyImage(image, "image");
            const TextureCorners c = toFixed<4, 3>(corners, "corners_world");
            return r.addTexture(img, c);
          },
          py::arg("image"), py::arg("corners_world"),
          "Add an (H, W) uint8 texture; corners_world (4, 3) [m]: outer world corners of its top-left, "
          "top-right, bottom-right and bottom-left. It is seen from the side of "
          "(bottom-left - top-left) x (top-right - top-left). Returns its index. Raises ValueError "
          "for bad shapes or dtypes, or corners that are not a rectangle.")
      .def(
          "set_background",
          [](Scene3dRenderer &r, int level) {
            if (level < 0 || level > 255)
              throw InvalidInput("level: expected a grey level in [0, 255], got " + std::to_string(level));
            r.setBackground(static_cast<std::uint8_t>(level));
          },
          py::arg("level"),
          "Grey level (0-255) where no texture is seen. Raises ValueError outside [0, 255].")
      .def_property_readonly("background", &Scene3dRenderer::background,
                             "Grey level where no texture is seen.")
      .def_property_readonly("texture_count", &Scene3dRenderer::textureCount, "Number of textures added.")
      .def_property_readonly("is_planar", &Scene3dRenderer::isPlanar,
                             "True when every texture lies on z = 0 facing +z (SceneRenderer's path).")
      .def("__len__", &Scene3dRenderer::textureCount, "Number of textures added.")
      .def(
          "texture_corners",
          [](const Scene3dRenderer &r, std::size_t i) {
            return Eigen::Matrix<double, 4, 3>(r.textureCorners(i));
          },
          py::arg("index"), "(4, 3) outer world corners of texture `index`.")
      .def(
          "set_texture_corners",
          [](Scene3dRenderer &r, std::size_t i, ArrayLike corners) {
            r.setTextureCorners(i, toFixed<4, 3>(corners, "corners_world"));
          },
          py::arg("index"), py::arg("corners_world"),
          "Move texture `index` to new (4, 3) outer world corners (checked as add_texture's); the "
          "views are then drawn with the depth test. Raises ValueError for a bad index or corners.")
      .def("set_texture_hidden", &Scene3dRenderer::setTextureHidden, py::arg("index"),
           py::arg("hidden") = true,
           "Hide texture `index` (neither drawn nor labelled), or show it again with hidden=False. "
           "Raises ValueError for a bad index.")
      .def("texture_hidden", &Scene3dRenderer::textureHidden, py::arg("index"),
           "True when texture `index` is hidden.")
      .def("set_lighting", &Scene3dRenderer::setLighting, py::arg("gain") = 1.0, py::arg("bias") = 0.0,
           py::arg("gamma") = 1.0,
           "The lighting of the textures' texels (not the background): I -> 255 gain (I / 255)^gamma + "
           "bias, clipped to [0, 255]. Raises ValueError unless gain >= 0, gamma > 0 and bias are "
           "finite. (1, 0, 1) is no change.")
      .def(
          "set_gradient",
          [](Scene3dRenderer &r, ArrayLike g) { r.setGradient(toFixed<3, 1>(g, "gradient")); },
          py::arg("gradient"),
          "A light falloff: a texel at world point p times 1 + g.p (g (3,) per metre), clipped to "
          "[0.2, 2], after the lighting. Zeros is no change.")
      .def_property_readonly("conditioned", &Scene3dRenderer::conditioned,
                             "True when a texture was moved or hidden, or a lighting or gradient is "
                             "set (every view then drawn with the depth test).")
      .def(
          "render",
          [](const Scene3dRenderer &r, ArrayLike wMc, const CameraIntrinsics &cam) {
            const Pose M = checkedPose(wMc, "wMc");
            vpImage<unsigned char> img;
            {
              py::gil_scoped_release release;
              r.render(M, cam, img);
            }
            return fromGreyImage(img);
          },
          py::arg("wMc"), py::arg("camera"),
          "(H, W) uint8 C-contiguous view from a camera at pose wMc (4x4, camera in world).")
      .def(
          "render_labels",
          [](const Scene3dRenderer &r, ArrayLike wMc, const CameraIntrinsics &cam) {
            const Pose M = checkedPose(wMc, "wMc");
            vpImage<unsigned char> img;
            vpImage<int> labels;
            {
              py::gil_scoped_release release;
              r.render(M, cam, img, &labels);
            }
            return py::make_tuple(fromGreyImage(img), fromLabels(labels));
          },
          py::arg("wMc"), py::arg("camera"),
          "(image, labels): the view as render() gives it, and an (H, W) int32 array of the index "
          "of the texture seen at each pixel (-1 where none is).");
}

} // namespace vmserv::bind
