#include "bindings.hpp"
#include "convert.hpp"
#include "convert_image.hpp"

#include "vmserv/sim/scene_renderer.hpp"
#include "vmserv/sim/simulated_camera.hpp"

namespace vmserv::bind {

namespace {
Pose toPose(const py::handle &obj, const std::string &name) {
  const Pose M = toFixed<4, 4>(obj, name);
  requireRigid(M, name);
  return M;
}
} // namespace

void bindScene(py::module_ &m) {
  py::class_<SceneRenderer>(
      m, "SceneRenderer",
      "Grey photographs lying face up on the world plane z = 0, rendered through ViSP's "
      "vpImageSimulator (bilinear). Textures are composited in the order added.")
      .def(py::init<>(), "An empty scene (background grey level 0).")
      .def(
          "add_texture",
          [](SceneRenderer &r, ArrayLike image, ArrayLike corners) {
            const vpImage<unsigned char> img = toGreyImage(image, "image");
            const TextureCorners c = toFixed<4, 3>(corners, "corners_world");
            return r.addTexture(img, c);
          },
          py::arg("image"), py::arg("corners_world"),
          "Add an (H, W) uint8 texture; corners_world (4, 3): outer world corners of its top-left, "
          "top-right, bottom-right and bottom-left (z = 0, clockwise seen from above) [m]. Returns its "
          "index. Raises ValueError for bad shapes or dtypes.")
      .def(
          "set_background",
          [](SceneRenderer &r, int level) {
            if (level < 0 || level > 255)
              throw InvalidInput("level: expected a grey level in [0, 255], got " + std::to_string(level));
            r.setBackground(static_cast<std::uint8_t>(level));
          },
          py::arg("level"),
          "Grey level (0-255) where no texture is seen. Raises ValueError outside [0, 255].")
      .def_property_readonly("background", &SceneRenderer::background, "Grey level where no texture is seen.")
      .def_property_readonly("texture_count", &SceneRenderer::textureCount, "Number of textures added.")
      .def("__len__", &SceneRenderer::textureCount, "Number of textures added.")
      .def(
          "texture_corners",
          [](const SceneRenderer &r, std::size_t i) {
            return Eigen::Matrix<double, 4, 3>(r.textureCorners(i));
          },
          py::arg("index"), "(4, 3) outer world corners of texture `index`.")
      .def(
          "render",
          [](const SceneRenderer &r, ArrayLike wMc, const CameraIntrinsics &cam) {
            const Pose M = toPose(wMc, "wMc");
            vpImage<unsigned char> img;
            {
              py::gil_scoped_release release;
              r.render(M, cam, img);
            }
            return fromGreyImage(img);
          },
          py::arg("wMc"), py::arg("camera"),
          "(H, W) uint8 C-contiguous view from a camera at pose wMc (4x4, camera in world).");

  // The speed limits are plain class attributes (a float carries no docstring): the class's
  // docstring states them.
  py::class_<SimulatedCamera> cam(
      m, "SimulatedCamera",
      "Free-flying camera (ViSP's vpSimulatorCamera): apply_twist(v, dt) sets "
      "wMc <- wMc exp(v dt), v = [vx vy vz wx wy wz] in the camera frame. Class "
      "attributes max_translation_velocity [m/s] and max_rotation_velocity [rad/s]: "
      "the largest speeds apply_twist accepts; max_time_step [s], its largest dt.");
  cam.def(py::init([](ArrayLike wMc) { return SimulatedCamera(toPose(wMc, "wMc")); }), py::arg("wMc"),
          "A camera at the (4, 4) rigid pose wMc (camera in world). Raises ValueError for a pose that is "
          "not rigid.")
      .def_property_readonly("pose", &SimulatedCamera::pose, "(4, 4) wMc, camera in world")
      .def(
          "set_pose", [](SimulatedCamera &c, ArrayLike wMc) { c.setPose(toPose(wMc, "wMc")); },
          py::arg("wMc"), "Move the camera to the (4, 4) rigid pose wMc (camera in world).")
      .def(
          "apply_twist",
          [](SimulatedCamera &c, ArrayLike twist, double dt) {
            c.applyTwist(toFixed<6, 1>(twist, "twist"), dt);
          },
          py::arg("twist"), py::arg("dt"),
          "Apply the camera-frame twist (6,) [m/s, rad/s] for 0 <= dt <= max_time_step seconds. Raises "
          "ValueError for a non-finite value, a component beyond the speed limits or dt out of range.");
  cam.attr("max_translation_velocity") = SimulatedCamera::kMaxTranslationVelocity;
  cam.attr("max_rotation_velocity") = SimulatedCamera::kMaxRotationVelocity;
  cam.attr("max_time_step") = SimulatedCamera::kMaxTimeStep;
}

} // namespace vmserv::bind
