// The route-following law of teach and repeat (pure pursuit along a polyline).
#include "bindings.hpp"
#include "convert.hpp"

#include "vmserv/control/route_following_law.hpp"

#include <cmath>
#include <vector>

namespace vmserv::bind {

namespace {

double finiteArg(const py::handle &obj, const std::string &name) {
  if (PyBool_Check(obj.ptr()))
    throw InvalidInput(name + ": expected a number, got a boolean");
  const double v = py::cast<double>(obj);
  if (!std::isfinite(v))
    throw InvalidInput(name + ": expected a finite number, got " + std::to_string(v));
  return v;
}

} // namespace

void bindRouteFollowing(py::module_ &m) {
  py::class_<RouteFollowingCommand>(
      m, "RouteFollowingCommand",
      "One command of the route-following law and where the base is on the route.")
      .def_readonly("v", &RouteFollowingCommand::v, "forward speed [m/s]")
      .def_readonly("omega", &RouteFollowingCommand::omega, "turn rate [rad/s]")
      .def_readonly("lateral", &RouteFollowingCommand::lateral,
                    "signed distance from the route, left positive [m]")
      .def_readonly("heading", &RouteFollowingCommand::heading, "heading minus the route's direction [rad]")
      .def_readonly("along", &RouteFollowingCommand::along, "arc length from the route's first point [m]")
      .def_readonly("remaining", &RouteFollowingCommand::remaining, "arc length still to go [m]")
      .def_readonly("segment", &RouteFollowingCommand::segment, "the segment projected on (the next hint)")
      .def_readonly("arrived", &RouteFollowingCommand::arrived, "within the arrival tolerance: zero command");

  py::class_<RouteFollowingLaw>(
      m, "RouteFollowingLaw",
      "Pure pursuit of a unicycle base along a route (a polyline on the floor): the route's point one "
      "look-ahead distance beyond the base's projection, at the route's speed, slowing down to stop on its "
      "last point along its last heading (cpp/include/vmserv/control/route_following_law.hpp).")
      .def(
          py::init([](py::object speed, py::object lookahead, py::object approachGain, py::object minSpeed,
                      py::object arrivalTolerance, py::object arrivalHeadingTolerance,
                      py::object maxAngularSpeed, py::object turnInPlaceAngle, int searchSegments) {
            RouteFollowingParams p;
            p.speed = finiteArg(speed, "speed");
            p.lookahead = finiteArg(lookahead, "lookahead");
            p.approachGain = finiteArg(approachGain, "approach_gain");
            p.minSpeed = finiteArg(minSpeed, "min_speed");
            p.arrivalTolerance = finiteArg(arrivalTolerance, "arrival_tolerance");
            p.arrivalHeadingTolerance = finiteArg(arrivalHeadingTolerance, "arrival_heading_tolerance");
            p.maxAngularSpeed = finiteArg(maxAngularSpeed, "max_angular_speed");
            p.turnInPlaceAngle = finiteArg(turnInPlaceAngle, "turn_in_place_angle");
            if (searchSegments < 1)
              throw InvalidInput("search_segments: expected an integer >= 1, got " +
                                 std::to_string(searchSegments));
            p.searchSegments = static_cast<std::size_t>(searchSegments);
            return std::make_unique<RouteFollowingLaw>(p);
          }),
          py::arg("speed") = 0.5, py::arg("lookahead") = 0.6, py::arg("approach_gain") = 1.0,
          py::arg("min_speed") = 0.02, py::arg("arrival_tolerance") = 0.005,
          py::arg("arrival_heading_tolerance") = 0.005, py::arg("max_angular_speed") = 1.0,
          py::arg("turn_in_place_angle") = 1.3, py::arg("search_segments") = 4,
          "speed [m/s] > 0, lookahead [m] > 0, approach_gain [1/s] > 0 (v <= gain * remaining), min_speed in "
          "(0, speed], arrival_tolerance [m] > 0, arrival_heading_tolerance [rad] in (0, pi), "
          "max_angular_speed [rad/s] > 0, turn_in_place_angle in (0, pi], "
          "search_segments >= 1. ValueError naming a bad argument.")
      .def(
          "compute",
          [](const RouteFollowingLaw &law, ArrayLike route, py::object x, py::object y, py::object theta,
             int hint, py::object beyond, py::object endHeading) {
            const Points2 r = toPoints2(route, "route");
            std::vector<Eigen::Vector2d> pts;
            for (Eigen::Index i = 0; i < r.rows(); ++i)
              pts.emplace_back(r(i, 0), r(i, 1));
            if (hint < 0)
              throw InvalidInput("hint: expected an integer >= 0, got " + std::to_string(hint));
            BasePose2 pose{finiteArg(x, "x"), finiteArg(y, "y"), finiteArg(theta, "theta")};
            double heading;
            if (endHeading.is_none()) {
              if (r.rows() < 2)
                throw InvalidInput("route: expected at least two points, got " + std::to_string(r.rows()));
              heading = std::atan2(r(r.rows() - 1, 1) - r(r.rows() - 2, 1),
                                   r(r.rows() - 1, 0) - r(r.rows() - 2, 0));
            } else {
              heading = finiteArg(endHeading, "end_heading");
            }
            return law.compute(pts, pose, static_cast<std::size_t>(hint), finiteArg(beyond, "beyond"),
                               heading);
          },
          py::arg("route"), py::arg("x"), py::arg("y"), py::arg("theta"), py::arg("hint") = 0,
          py::arg("beyond") = 0.0, py::arg("end_heading") = py::none(),
          "The command for a base at (x, y, theta) on route ((N, 2), N >= 2 distinct points, in the pose's "
          "frame): "
          "segments hint .. hint + search_segments - 1 are searched for the projection; beyond: the route's "
          "length "
          "after its last point (0: the last point is the end); end_heading: the heading at the end "
          "(default: the "
          "last segment's).")
      .def_property_readonly(
          "lookahead", [](const RouteFollowingLaw &l) { return l.params().lookahead; }, "[m]")
      .def_property_readonly(
          "speed", [](const RouteFollowingLaw &l) { return l.params().speed; }, "[m/s]");
}

} // namespace vmserv::bind
