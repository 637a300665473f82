// The differential-drive base's kinematics (vpSimulatorPioneer's integration) and the velocity
// twist matrix, for the mobile robot of vmserv.robots.mobile_base.
#include "bindings.hpp"
#include "convert.hpp"

#include "vmserv/sim/unicycle_base.hpp"

#include <pybind11/eigen.h>

namespace py = pybind11;

namespace vmserv::bind {

void bindMobile(py::module_ &m) {
  py::class_<UnicycleBase>(
      m, "UnicycleBase",
      "A differential-drive base on the floor z = 0 (frame e: x forward, z up, origin at "
      "the axle's centre), (v, omega) integrated as ViSP's vpSimulatorPioneer.")
      .def(py::init<double, double, double>(), py::arg("x") = 0.0, py::arg("y") = 0.0, py::arg("theta") = 0.0,
           "A base at (x, y) [m] with heading theta [rad] about the world's z.")
      .def("apply_velocity", &UnicycleBase::applyVelocity, py::arg("v"), py::arg("omega"), py::arg("dt"),
           "Apply v [m/s] along x_e and omega [rad/s] about z_e for dt >= 0 s: x += v cos(theta) dt, "
           "y += v sin(theta) dt, theta += omega dt. ValueError on non-finite values, dt < 0, or a motion "
           "whose state would not be finite (the state is then unchanged).")
      .def("set_state", &UnicycleBase::setState, py::arg("x"), py::arg("y"), py::arg("theta"),
           "Put the base at (x, y) [m], heading theta [rad].")
      .def_property_readonly(
          "state", [](const UnicycleBase &b) { return std::make_tuple(b.x(), b.y(), b.theta()); },
          "(x, y, theta) [m, m, rad].")
      .def_property_readonly("pose", &UnicycleBase::pose, "wMe (4, 4): the base frame in the world.")
      .def_static("eJe", &UnicycleBase::eJe, "eJe (6, 2): the base-frame twist of qdot = (v, omega).");
  m.def(
      "velocity_twist_matrix", [](ArrayLike aMb) { return velocityTwistMatrix(toFixed<4, 4>(aMb, "aMb")); },
      py::arg("aMb"), "aVb (6, 6) = [R, [t]x R; 0, R] of the pose aMb (4, 4): a twist in b to a twist in a.");
}

} // namespace vmserv::bind
