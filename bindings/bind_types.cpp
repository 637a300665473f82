#include "bindings.hpp"
#include "convert.hpp"

namespace vmserv::bind {

void bindTypes(py::module_ &m) {
  py::class_<CameraIntrinsics>(m, "CameraIntrinsics",
                               "Pinhole intrinsics in pixels: u = px x + u0, v = py y + v0 (no distortion).")
      .def(py::init([](double px, double py_, double u0, double v0, int width, int height) {
             CameraIntrinsics c{px, py_, u0, v0, width, height};
             c.validate();
             return c;
           }),
           py::arg("px") = 600.0, py::arg("py") = 600.0, py::arg("u0") = 320.0, py::arg("v0") = 240.0,
           py::arg("width") = 640, py::arg("height") = 480)
      .def_readonly("px", &CameraIntrinsics::px)
      .def_readonly("py", &CameraIntrinsics::py)
      .def_readonly("u0", &CameraIntrinsics::u0)
      .def_readonly("v0", &CameraIntrinsics::v0)
      .def_readonly("width", &CameraIntrinsics::width)
      .def_readonly("height", &CameraIntrinsics::height)
      .def_property_readonly("K", &CameraIntrinsics::K, "3x3 intrinsic matrix")
      .def(
          "to_metric",
          [](const CameraIntrinsics &c, py::handle p) {
            return fromPoints2(c.toMetric(toPoints2(p, "pixels")));
          },
          py::arg("pixels"), "Nx2 pixel (u, v) -> Nx2 normalized metric (x, y)")
      .def(
          "to_pixels",
          [](const CameraIntrinsics &c, py::handle p) {
            return fromPoints2(c.toPixels(toPoints2(p, "metric")));
          },
          py::arg("metric"), "Nx2 normalized metric (x, y) -> Nx2 pixel (u, v)")
      .def("__repr__", [](const CameraIntrinsics &c) {
        std::ostringstream os;
        os << "CameraIntrinsics(px=" << c.px << ", py=" << c.py << ", u0=" << c.u0 << ", v0=" << c.v0
           << ", width=" << c.width << ", height=" << c.height << ")";
        return os.str();
      });
}

} // namespace vmserv::bind
