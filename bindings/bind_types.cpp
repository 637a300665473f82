#include "bindings.hpp"
#include "convert.hpp"

namespace vmserv::bind {

void bindTypes(py::module_ &m) {
  py::class_<CameraIntrinsics>(m, "CameraIntrinsics",
                               "Pinhole intrinsics in pixels: u = px x + u0, v = py y + v0 (no distortion).")
      .def(
          py::init([](double px, double py_, double u0, double v0, int width, int height) {
            CameraIntrinsics c{px, py_, u0, v0, width, height};
            c.validate();
            return c;
          }),
          py::arg("px") = 600.0, py::arg("py") = 600.0, py::arg("u0") = 320.0, py::arg("v0") = 240.0,
          py::arg("width") = 640, py::arg("height") = 480,
          "Focal lengths px, py [px] > 0, principal point (u0, v0) [px], image size width x height [px] > 0. "
          "Focal lengths in [1e-3, 1e7], |u0|, |v0| <= 1e7, at most 100 megapixels. Raises ValueError for a "
          "value out of range.")
      .def_readonly("px", &CameraIntrinsics::px, "Horizontal focal length [px].")
      .def_readonly("py", &CameraIntrinsics::py, "Vertical focal length [px].")
      .def_readonly("u0", &CameraIntrinsics::u0, "Principal point, column [px].")
      .def_readonly("v0", &CameraIntrinsics::v0, "Principal point, row [px].")
      .def_readonly("width", &CameraIntrinsics::width, "Image width [px].")
      .def_readonly("height", &CameraIntrinsics::height, "Image height [px].")
      .def_property_readonly("K", &CameraIntrinsics::K,
                             "(3, 3) intrinsic matrix K = [px 0 u0; 0 py v0; 0 0 1].")
      .def(
          "to_metric",
          [](const CameraIntrinsics &c, ArrayLike p) {
            return fromPoints2(finiteResult(c.toMetric(toPoints2(p, "pixels")), "to_metric"));
          },
          py::arg("pixels"), "(N, 2) pixel points (u, v) -> (N, 2) normalized metric points (x, y).")
      .def(
          "to_pixels",
          [](const CameraIntrinsics &c, ArrayLike p) {
            return fromPoints2(finiteResult(c.toPixels(toPoints2(p, "metric")), "to_pixels"));
          },
          py::arg("metric"), "(N, 2) normalized metric points (x, y) -> (N, 2) pixel points (u, v).")
      .def(
          "__repr__",
          [](const CameraIntrinsics &c) {
            std::ostringstream os;
            os << "CameraIntrinsics(px=" << c.px << ", py=" << c.py << ", u0=" << c.u0 << ", v0=" << c.v0
               << ", width=" << c.width << ", height=" << c.height << ")";
            return os.str();
          },
          "CameraIntrinsics(px=..., py=..., u0=..., v0=..., width=..., height=...).");
}

} // namespace vmserv::bind
