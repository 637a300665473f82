#pragma once
/** \file route_following_law.hpp
 *  \brief The law that drives a unicycle base (qdot = (v, omega) at its axle's centre) along a
 *  route, a polyline on the floor: pure pursuit (Coulter, 1992) of the route's point one
 *  look-ahead distance beyond the base's projection on it, at the route's speed, slowing down to
 *  stop on the route's last point with the route's last heading.
 *
 *  On a circle of any radius a base on the route and along it is commanded exactly the circle's
 *  curvature (the chord to the look-ahead point subtends it), so curves need no feed-forward; off
 *  the route, the base joins it over about one look-ahead distance. Past its last point the route
 *  goes on straight along the last heading; on the end the base turns in place to the end's
 *  heading (pure pursuit aligns it only over a distance) and stops. Within the last look-ahead distance the
 * look-ahead shrinks to a third of it, so that the base arrives on the end's line and aligned with it.
 *
 *  The same law steers the base while a route is taught (on its true pose and the route file's
 *  waypoints) and while it is repeated (on the pose measured from the images, relative to the
 *  taught key frames).
 */
#include <Eigen/Dense>

#include <cstddef>
#include <vector>

namespace vmserv {

/** \brief The parameters of the route-following law. */
struct RouteFollowingParams {
  double speed = 0.5;                     ///< forward speed along the route [m/s], > 0
  double lookahead = 0.6;                 ///< pure pursuit's look-ahead distance [m], > 0
  double approachGain = 1.0;              ///< near the end v <= approachGain * remaining [1/s], > 0
  double minSpeed = 0.02;                 ///< ... but at least this until arrived [m/s], in (0, speed]
  double arrivalTolerance = 0.005;        ///< on the end within this distance along the route [m], > 0
  double arrivalHeadingTolerance = 0.005; ///< ... then turned in place to its heading within this [rad]
  double maxAngularSpeed = 1.0;           ///< |omega| at most this, v scaled with it [rad/s], > 0
  double turnInPlaceAngle = 1.3;          ///< look-ahead point this far off the heading: turn in place [rad]
  std::size_t searchSegments = 4;         ///< segments searched for the projection, from the hint, >= 1

  /** \brief Throws InvalidInput naming the first field out of its range. */
  void validate() const;
};

/** \brief The base's pose in the route's frame (the floor's x, y; heading about z). */
struct BasePose2 {
  double x = 0.0, y = 0.0, theta = 0.0;
};

/** \brief One command and where the base is on the route. */
struct RouteFollowingCommand {
  double v = 0.0;          ///< [m/s]
  double omega = 0.0;      ///< [rad/s]
  double lateral = 0.0;    ///< signed distance from the route, left of it positive [m]
  double heading = 0.0;    ///< heading minus the route's direction there, in (-pi, pi] [rad]
  double along = 0.0;      ///< arc length from the route's first point to the projection [m]
  double remaining = 0.0;  ///< arc length still to go, beyond the given points included [m]
  std::size_t segment = 0; ///< the segment the base projects on (the next call's hint)
  bool arrived = false;    ///< on the end and on its heading: the command is zero
};

/** \brief Pure pursuit along a polyline (see the file's comment). Stateless. */
class RouteFollowingLaw {
public:
  explicit RouteFollowingLaw(const RouteFollowingParams &params = {});

  /** \brief The command for a base at \p pose on \p route ((N, 2), N >= 2, in the pose's frame).
   *
   *  \param hint the segment the base was on at the last call; segments hint .. hint +
   *         searchSegments - 1 are searched, so that a route passing twice by one place (a loop)
   *         is followed in order.
   *  \param beyond the route's length after its last given point (a window of a longer route),
   *         0 when the last point is the route's end.
   *  \param endHeading the route's heading at its last point [rad]: the direction of its
   *         straight continuation.
   *  Throws InvalidInput on a non-finite pose, a route with fewer than two distinct points or
   *  non-finite ones, a negative or non-finite \p beyond, or a hint past the last segment. */
  RouteFollowingCommand compute(const std::vector<Eigen::Vector2d> &route, const BasePose2 &pose,
                                std::size_t hint, double beyond, double endHeading) const;

  const RouteFollowingParams &params() const { return m_params; }

private:
  /** On the end: turn in place to the end's heading, then stop (arrived). */
  void settle(double theta, double endHeading, RouteFollowingCommand &out) const;
  /** Pure pursuit of \p target: the arc through it, slowed to the approach speed and to the
   *  largest turn rate; a turn in place when it lies too far to a side. */
  void pursue(const BasePose2 &pose, const Eigen::Vector2d &target, RouteFollowingCommand &out) const;

  RouteFollowingParams m_params;
};

} // namespace vmserv
