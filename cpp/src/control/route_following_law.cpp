#include "vmserv/control/route_following_law.hpp"

#include "vmserv/types.hpp"

#include <algorithm>
#include <cmath>
#include <string>

namespace vmserv {

namespace {

double wrapAngle(double a) {
  a = std::remainder(a, 2.0 * M_PI);
  return a <= -M_PI ? a + 2.0 * M_PI : a;
}

void require(bool ok, const std::string &field, const std::string &rule) {
  if (!ok)
    throw InvalidInput("route following: " + field + " must be " + rule);
}

/** The route as followed: its points with a repeated point dropped (its segment would have no
 *  direction), the given segment index of each kept segment, and the arc length at each point. */
struct Polyline {
  std::vector<Eigen::Vector2d> pts;
  std::vector<std::size_t> segmentOf;
  std::vector<double> cumulative;

  std::size_t segments() const { return pts.size() - 1; }
  double length() const { return cumulative.back(); }
};

Polyline polylineOf(const std::vector<Eigen::Vector2d> &route) {
  Polyline line;
  for (std::size_t i = 0; i < route.size(); ++i) {
    if (!route[i].allFinite())
      throw InvalidInput("route following: route point " + std::to_string(i) + " is not finite");
    if (line.pts.empty() || (route[i] - line.pts.back()).norm() > 1e-9) {
      if (!line.pts.empty())
        line.segmentOf.push_back(i - 1);
      line.pts.push_back(route[i]);
    }
  }
  if (line.pts.size() < 2)
    throw InvalidInput("route following: the route needs at least two distinct points");
  line.cumulative.assign(line.pts.size(), 0.0);
  for (std::size_t i = 0; i + 1 < line.pts.size(); ++i)
    line.cumulative[i + 1] = line.cumulative[i] + (line.pts[i + 1] - line.pts[i]).norm();
  return line;
}

/** Where \p p projects on segments first .. last - 1: the segment nearest to it and the arc length
 *  along it. Before the first point and past the last, the route's ends go on straight. */
struct Projection {
  std::size_t segment;
  double t;
};

Projection nearestOnRoute(const Polyline &line, const Eigen::Vector2d &p, std::size_t first,
                          std::size_t last) {
  const std::size_t nseg = line.segments();
  double best = INFINITY;
  Projection out{first, 0.0};
  for (std::size_t i = first; i < last; ++i) {
    const Eigen::Vector2d a = line.pts[i], d = line.pts[i + 1] - line.pts[i];
    const double len = d.norm();
    double t = (p - a).dot(d / len);
    if (i > 0)
      t = std::max(t, 0.0);
    if (i + 1 < nseg)
      t = std::min(t, len);
    const double dist = (p - (a + t * d / len)).norm();
    if (dist < best - 1e-12) {
      best = dist;
      out = {i, t};
    }
  }
  return out;
}

/** The point at arc length \p s along the route from segment \p from on, or on its continuation
 *  past the end: straight on when the route goes on \p beyond, else along \p endHeading. */
Eigen::Vector2d pointAlong(const Polyline &line, std::size_t from, double s, double beyond,
                           double endHeading) {
  const std::size_t nseg = line.segments();
  const std::vector<double> &cumulative = line.cumulative;
  if (s <= cumulative[nseg]) {
    std::size_t k = from;
    while (k + 1 < nseg && cumulative[k + 1] < s)
      ++k;
    const double len = cumulative[k + 1] - cumulative[k];
    return line.pts[k] + (s - cumulative[k]) / len * (line.pts[k + 1] - line.pts[k]);
  }
  const Eigen::Vector2d dir = beyond > 0.0
                                  ? Eigen::Vector2d((line.pts[nseg] - line.pts[nseg - 1]).normalized())
                                  : Eigen::Vector2d(std::cos(endHeading), std::sin(endHeading));
  return line.pts[nseg] + (s - cumulative[nseg]) * dir;
}

} // namespace

void RouteFollowingParams::validate() const {
  auto positive = [](double v) { return std::isfinite(v) && v > 0.0; };
  require(positive(speed), "speed", "a finite number > 0 m/s");
  require(positive(lookahead), "lookahead", "a finite number > 0 m");
  require(positive(approachGain), "approach_gain", "a finite number > 0 1/s");
  require(positive(minSpeed) && minSpeed <= speed, "min_speed", "in (0, speed] m/s");
  require(positive(arrivalTolerance), "arrival_tolerance", "a finite number > 0 m");
  require(positive(maxAngularSpeed), "max_angular_speed", "a finite number > 0 rad/s");
  require(positive(turnInPlaceAngle) && turnInPlaceAngle <= M_PI, "turn_in_place_angle", "in (0, pi] rad");
  require(positive(arrivalHeadingTolerance) && arrivalHeadingTolerance < M_PI, "arrival_heading_tolerance",
          "in (0, pi) rad");
  require(searchSegments >= 1, "search_segments", ">= 1");
}

RouteFollowingLaw::RouteFollowingLaw(const RouteFollowingParams &params)
    : m_params(params) {
  m_params.validate();
}

RouteFollowingCommand RouteFollowingLaw::compute(const std::vector<Eigen::Vector2d> &route,
                                                 const BasePose2 &pose, std::size_t hint, double beyond,
                                                 double endHeading) const {
  if (!std::isfinite(pose.x) || !std::isfinite(pose.y) || !std::isfinite(pose.theta))
    throw InvalidInput("route following: the base pose must be finite");
  if (!std::isfinite(beyond) || beyond < 0.0)
    throw InvalidInput("route following: beyond must be a finite length >= 0 m");
  if (!std::isfinite(endHeading))
    throw InvalidInput("route following: end_heading must be finite");
  const Polyline line = polylineOf(route);
  if (hint + 1 >= route.size())
    throw InvalidInput("route following: hint " + std::to_string(hint) + " is past the route's last segment");
  const std::size_t nseg = line.segments();
  std::size_t first = 0;
  while (first + 1 < nseg && line.segmentOf[first] < hint)
    ++first;
  const Eigen::Vector2d p(pose.x, pose.y);
  const Projection on = nearestOnRoute(line, p, first, std::min(nseg, first + m_params.searchSegments));

  RouteFollowingCommand out;
  const Eigen::Vector2d a = line.pts[on.segment];
  const Eigen::Vector2d u = (line.pts[on.segment + 1] - a).normalized();
  const Eigen::Vector2d r = p - a;
  out.segment = line.segmentOf[on.segment];
  out.lateral = u.x() * r.y() - u.y() * r.x();
  out.heading = wrapAngle(pose.theta - std::atan2(u.y(), u.x()));
  out.along = line.cumulative[on.segment] + on.t;
  out.remaining = line.length() - out.along + beyond;
  if (out.remaining <= m_params.arrivalTolerance && beyond == 0.0) {
    settle(pose.theta, endHeading, out);
    return out;
  }
  // The look-ahead point: one look-ahead distance further along the route and its continuation;
  // within the last look-ahead distance it shrinks to a third, so that the base settles on the
  // end's line and heading before it stops there.
  const double lookahead = std::min(m_params.lookahead, std::max(m_params.lookahead / 3.0, out.remaining));
  const Eigen::Vector2d target =
      pointAlong(line, on.segment, std::max(out.along, 0.0) + lookahead, beyond, endHeading);
  pursue(pose, target, out);
  return out;
}

void RouteFollowingLaw::settle(double theta, double endHeading, RouteFollowingCommand &out) const {
  const double error = wrapAngle(theta - endHeading);
  if (std::abs(error) <= m_params.arrivalHeadingTolerance) {
    out.arrived = true;
    return;
  }
  out.omega = std::clamp(-2.0 * error, -m_params.maxAngularSpeed, m_params.maxAngularSpeed);
}

void RouteFollowingLaw::pursue(const BasePose2 &pose, const Eigen::Vector2d &target,
                               RouteFollowingCommand &out) const {
  const Eigen::Vector2d dt = target - Eigen::Vector2d(pose.x, pose.y);
  const double c = std::cos(pose.theta), sn = std::sin(pose.theta);
  const double xl = c * dt.x() + sn * dt.y(), yl = -sn * dt.x() + c * dt.y();
  const double alpha = std::atan2(yl, xl);
  const double wmax = m_params.maxAngularSpeed;
  if (std::abs(alpha) > m_params.turnInPlaceAngle) {
    out.v = 0.0;
    out.omega = std::clamp(2.0 * alpha, -wmax, wmax);
    return;
  }
  double v = std::min(m_params.speed, std::max(m_params.minSpeed, m_params.approachGain * out.remaining));
  const double curvature = 2.0 * yl / (xl * xl + yl * yl);
  double omega = v * curvature;
  if (std::abs(omega) > wmax) {
    v *= wmax / std::abs(omega);
    omega = std::copysign(wmax, omega);
  }
  out.v = v;
  out.omega = omega;
}

} // namespace vmserv
