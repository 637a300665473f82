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
  // The route's points, a repeated point dropped (its segment would have no direction).
  std::vector<Eigen::Vector2d> pts;
  std::vector<std::size_t> segmentOf; // given segment index of each kept segment
  for (std::size_t i = 0; i < route.size(); ++i) {
    if (!route[i].allFinite())
      throw InvalidInput("route following: route point " + std::to_string(i) + " is not finite");
    if (pts.empty() || (route[i] - pts.back()).norm() > 1e-9) {
      if (!pts.empty())
        segmentOf.push_back(i - 1);
      pts.push_back(route[i]);
    }
  }
  if (pts.size() < 2)
    throw InvalidInput("route following: the route needs at least two distinct points");
  if (hint + 1 >= route.size())
    throw InvalidInput("route following: hint " + std::to_string(hint) + " is past the route's last segment");
  const std::size_t nseg = pts.size() - 1;
  std::vector<double> cumulative(pts.size(), 0.0);
  for (std::size_t i = 0; i < nseg; ++i)
    cumulative[i + 1] = cumulative[i] + (pts[i + 1] - pts[i]).norm();
  std::size_t first = 0;
  while (first + 1 < nseg && segmentOf[first] < hint)
    ++first;
  const std::size_t last = std::min(nseg, first + m_params.searchSegments);

  const Eigen::Vector2d p(pose.x, pose.y);
  RouteFollowingCommand out;
  double best = INFINITY, bestT = 0.0;
  std::size_t bestSeg = first;
  for (std::size_t i = first; i < last; ++i) {
    const Eigen::Vector2d a = pts[i], d = pts[i + 1] - pts[i];
    const double len = d.norm();
    double t = (p - a).dot(d / len);
    if (i > 0)
      t = std::max(t, 0.0); // before the first point and past the last, the ends go on straight
    if (i + 1 < nseg)
      t = std::min(t, len);
    const double dist = (p - (a + t * d / len)).norm();
    if (dist < best - 1e-12) {
      best = dist;
      bestT = t;
      bestSeg = i;
    }
  }
  const Eigen::Vector2d a = pts[bestSeg];
  const Eigen::Vector2d u = (pts[bestSeg + 1] - a).normalized();
  const Eigen::Vector2d r = p - a;
  out.segment = segmentOf[bestSeg];
  out.lateral = u.x() * r.y() - u.y() * r.x();
  out.heading = wrapAngle(pose.theta - std::atan2(u.y(), u.x()));
  out.along = cumulative[bestSeg] + bestT;
  out.remaining = cumulative[nseg] - out.along + beyond;
  if (out.remaining <= m_params.arrivalTolerance && beyond == 0.0) {
    // On the end: turn in place to the end's heading, then stop.
    const double error = wrapAngle(pose.theta - endHeading);
    if (std::abs(error) <= m_params.arrivalHeadingTolerance) {
      out.arrived = true;
      return out;
    }
    out.omega = std::clamp(-2.0 * error, -m_params.maxAngularSpeed, m_params.maxAngularSpeed);
    return out;
  }
  // The look-ahead point: one look-ahead distance further along the route and its continuation;
  // within the last look-ahead distance it shrinks to a third, so that the base settles on the
  // end's line and heading before it stops there.
  const double lookahead = std::min(m_params.lookahead, std::max(m_params.lookahead / 3.0, out.remaining));
  const double s = std::max(out.along, 0.0) + lookahead;
  Eigen::Vector2d target;
  if (s <= cumulative[nseg]) {
    std::size_t k = bestSeg;
    while (k + 1 < nseg && cumulative[k + 1] < s)
      ++k;
    const double len = cumulative[k + 1] - cumulative[k];
    target = pts[k] + (s - cumulative[k]) / len * (pts[k + 1] - pts[k]);
  } else {
    const Eigen::Vector2d dir = beyond > 0.0 ? Eigen::Vector2d((pts[nseg] - pts[nseg - 1]).normalized())
                                             : Eigen::Vector2d(std::cos(endHeading), std::sin(endHeading));
    target = pts[nseg] + (s - cumulative[nseg]) * dir;
  }
  const Eigen::Vector2d dt = target - p;
  const double c = std::cos(pose.theta), sn = std::sin(pose.theta);
  const double xl = c * dt.x() + sn * dt.y(), yl = -sn * dt.x() + c * dt.y();
  const double alpha = std::atan2(yl, xl);
  const double wmax = m_params.maxAngularSpeed;
  if (std::abs(alpha) > m_params.turnInPlaceAngle) {
    out.v = 0.0;
    out.omega = std::clamp(2.0 * alpha, -wmax, wmax);
    return out;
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
  return out;
}

} // namespace vmserv
