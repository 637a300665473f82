// The pieces of the control law: the visibility potential, the interaction matrix, the twist bound.
#include "bindings.hpp"
#include "convert.hpp"

#include "vmserv/control/controller.hpp"
#include "vmserv/control/controller_params.hpp"
#include "vmserv/control/interaction.hpp"
#include "vmserv/control/potential.hpp"

#include <cmath>
#include <tuple>

namespace vmserv::bind {

void bindLaw(py::module_ &m) {
  py::class_<VisibilityPotential>(m, "VisibilityPotential",
                                  "The visibility potential of eq. (6) over the free area [u_min, u_max] x "
                                  "[v_min, v_max] (pixels): g(x) = x (atan(k pi x) / pi + t).")
      .def(py::init([](double uMin, double uMax, double vMin, double vMax, double k, double t) {
             for (const auto &[v, name] :
                  {std::pair{uMin, "u_min"}, {uMax, "u_max"}, {vMin, "v_min"}, {vMax, "v_max"}})
               ParamRule::finite().require(v, name);
             if (!(uMin < uMax) || !(vMin < vMax))
               throw InvalidInput("free area: expected u_min < u_max and v_min < v_max");
             paramRule("k").require(k, "k");
             paramRule("t").require(t, "t");
             VisibilityPotential p;
             p.uMin = uMin;
             p.uMax = uMax;
             p.vMin = vMin;
             p.vMax = vMax;
             p.k = k;
             p.t = t;
             return p;
           }),
           py::arg("u_min"), py::arg("u_max"), py::arg("v_min"), py::arg("v_max"), py::arg("k") = 1.0,
           py::arg("t") = 0.5,
           "The potential of the free area (pixels, finite, u_min < u_max, v_min < v_max), sharpness k > 0 "
           "[1/px], offset t. Raises ValueError naming a bad argument.")
      .def(
          "g",
          [](const VisibilityPotential &p, double x) {
            ParamRule::finite().require(x, "x");
            return finiteResult(p.g(x), "g");
          },
          py::arg("x"), "g(x) = x (atan(k pi x) / pi + t), x finite, in pixels.")
      .def(
          "dg",
          [](const VisibilityPotential &p, double x) {
            ParamRule::finite().require(x, "x");
            return finiteResult(p.dg(x), "dg");
          },
          py::arg("x"), "dg/dx = atan(k pi x) / pi + t + k x / (1 + (k pi x)^2), x finite, in pixels.")
      .def(
          "evaluate",
          [](const VisibilityPotential &p, ArrayLike pts) {
            Points2 g;
            const double v = p.evaluate(toPoints2(pts, "pixels"), &g);
            return std::make_tuple(finiteResult(v, "evaluate"), fromPoints2(finiteResult(g, "evaluate")));
          },
          py::arg("pixels"),
          "(V, dV/d(u, v)): the potential summed over (N, 2) pixel points and its (N, 2) gradient.");

  m.def(
      "interaction_matrix",
      [](ArrayLike metric, ArrayLike rho, double d) {
        return finiteResult(interactionMatrix(toPoints2(metric, "points"), toVector(rho, "rho"), d),
                            "interaction_matrix");
      },
      py::arg("points"), py::arg("rho"), py::arg("d"),
      "The (2N, 6) interaction matrix [S / d, Q] of N normalized metric points (x, y) (N, 2) with depth "
      "ratios rho (N,) (Z_j = rho_j d) and plane distance d [m]: d(x, y)/dt = L T for a camera twist T. "
      "Raises ValueError for bad shapes, non-positive rho or d.");

  m.def(
      "saturate_twist",
      [](ArrayLike t, double vmax, double wmax) {
        paramRule("max_linear_speed").require(vmax, "max_linear");
        paramRule("max_angular_speed").require(wmax, "max_angular");
        Vector6 v = toFixed<6, 1>(t, "twist");
        const double s = saturateTwist(v, vmax, wmax);
        return std::make_tuple(v, s);
      },
      py::arg("twist"), py::arg("max_linear"), py::arg("max_angular"),
      "(twist scaled so that |v| <= max_linear [m/s] and |w| <= max_angular [rad/s], direction kept; "
      "the scale used). twist is (6,) [vx vy vz wx wy wz], camera frame. Raises ValueError for a bad "
      "shape, a non-finite twist or a non-positive bound.");
}

} // namespace vmserv::bind
