// The route-following law of teach and repeat, in closed loop on the unicycle's exact kinematics
// (vpSimulatorPioneer's integration): a circle held without feed-forward, a lateral offset
// joined without overshoot, the end reached on its heading, a loop followed in order, bad input.
#include "vmserv/control/route_following_law.hpp"
#include "vmserv/sim/unicycle_base.hpp"
#include "vmserv/types.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <vector>

using namespace vmserv;

namespace {

std::vector<Eigen::Vector2d> straight(double length, double step) {
  std::vector<Eigen::Vector2d> r;
  for (double s = 0.0; s <= length + 1e-9; s += step)
    r.emplace_back(s, 0.0);
  return r;
}

// Distance from p to the polyline r.
double distanceTo(const std::vector<Eigen::Vector2d> &r, const Eigen::Vector2d &p) {
  double best = INFINITY;
  for (std::size_t i = 0; i + 1 < r.size(); ++i) {
    const Eigen::Vector2d d = r[i + 1] - r[i];
    const double t = std::clamp((p - r[i]).dot(d) / d.squaredNorm(), 0.0, 1.0);
    best = std::min(best, (p - (r[i] + t * d)).norm());
  }
  return best;
}

struct DriveResult {
  double maxLateral = 0.0, finalLateral = 0.0;
  RouteFollowingCommand last;
  int steps = 0;
  UnicycleBase base;
};

DriveResult drive(const RouteFollowingLaw &law, const std::vector<Eigen::Vector2d> &route, UnicycleBase base,
                  double skip, int maxSteps = 20000) {
  DriveResult run;
  std::size_t hint = 0;
  double travelled = 0.0;
  for (; run.steps < maxSteps; ++run.steps) {
    const RouteFollowingCommand c = law.compute(route, {base.x(), base.y(), base.theta()}, hint, 0.0,
                                                std::atan2(route.back().y() - route[route.size() - 2].y(),
                                                           route.back().x() - route[route.size() - 2].x()));
    EXPECT_TRUE(std::isfinite(c.v) && std::isfinite(c.omega));
    EXPECT_LE(std::abs(c.omega), law.params().maxAngularSpeed + 1e-12);
    EXPECT_LE(c.v, law.params().speed + 1e-12);
    hint = c.segment;
    run.last = c;
    if (c.arrived)
      break;
    base.applyVelocity(c.v, c.omega, 0.04);
    travelled += std::abs(c.v) * 0.04;
    if (travelled > skip)
      run.maxLateral = std::max(run.maxLateral, distanceTo(route, {base.x(), base.y()}));
  }
  run.finalLateral = distanceTo(route, {base.x(), base.y()});
  run.base = base;
  return run;
}

} // namespace

TEST(RouteFollowingLaw, HoldsACircleWithoutFeedForward) {
  std::vector<Eigen::Vector2d> circle;
  const double R = 1.0;
  for (int k = 0; k <= 90; ++k) { // three quarters of a circle, every 3 degrees (5 cm)
    const double a = k * M_PI / 120.0;
    circle.emplace_back(R * std::sin(a), R - R * std::cos(a));
  }
  RouteFollowingLaw law;
  DriveResult run = drive(law, circle, UnicycleBase(0.0, 0.0, 0.0), 0.0);
  EXPECT_TRUE(run.last.arrived);
  // the polyline's chords sit 3 mm inside the circle: the base stays within 1 cm of them
  EXPECT_LT(run.maxLateral, 0.01);
  const Eigen::Vector2d end = circle.back();
  EXPECT_LT((Eigen::Vector2d(run.base.x(), run.base.y()) - end).norm(), 0.01);
}

TEST(RouteFollowingLaw, JoinsTheRouteFromAnOffsetWithoutOvershoot) {
  const auto route = straight(8.1, 0.3); // 0 .. 8.1 m
  RouteFollowingLaw law;
  UnicycleBase start(0.0, 0.3, -10.0 * M_PI / 180.0); // 0.3 m to the left, turned 10 deg right
  std::size_t hint = 0;
  UnicycleBase base = start;
  double minY = INFINITY, yAt3m = INFINITY;
  for (int i = 0; i < 5000; ++i) {
    const auto c = law.compute(route, {base.x(), base.y(), base.theta()}, hint, 0.0, 0.0);
    hint = c.segment;
    if (c.arrived)
      break;
    base.applyVelocity(c.v, c.omega, 0.04);
    minY = std::min(minY, base.y());
    if (base.x() > 3.0 && !std::isfinite(yAt3m))
      yAt3m = base.y();
  }
  EXPECT_GT(minY, -0.02) << "overshoot to the other side";
  EXPECT_LT(std::abs(yAt3m), 0.02) << "not rejoined after 3 m";
  EXPECT_NEAR(base.x(), 8.1, 0.01);
  EXPECT_LT(std::abs(base.y()), 0.005);
  EXPECT_LT(std::abs(base.theta()), 1.0 * M_PI / 180.0);
}

TEST(RouteFollowingLaw, ArrivesOnTheEndsHeading) {
  // an L: 3 m along +x, then 2 m along +y; the end heading +y
  std::vector<Eigen::Vector2d> route;
  for (int k = 0; k <= 30; ++k)
    route.emplace_back(0.1 * k, 0.0);
  for (int k = 1; k <= 20; ++k)
    route.emplace_back(3.0, 0.1 * k);
  RouteFollowingLaw law;
  DriveResult run = drive(law, route, UnicycleBase(0.0, 0.0, 0.0), 0.0);
  ASSERT_TRUE(run.last.arrived);
  EXPECT_LT((Eigen::Vector2d(run.base.x(), run.base.y()) - route.back()).norm(), 0.01);
  // on the end, then turned in place to its heading (0.005 rad)
  EXPECT_LT(std::abs(std::remainder(run.base.theta() - M_PI / 2, 2 * M_PI)), 0.0051);
  // pure pursuit cuts the corner by a fraction of the look-ahead distance
  EXPECT_LT(run.maxLateral, 0.3);
}

TEST(RouteFollowingLaw, FollowsALoopInOrder) {
  // a square loop whose end is its start: the projection must not jump to the end at the start
  std::vector<Eigen::Vector2d> loop{{0, 0}, {4, 0}, {4, 4}, {0, 4}, {0, 0}};
  RouteFollowingLaw law;
  DriveResult run = drive(law, loop, UnicycleBase(0.0, 0.0, 0.0), 0.0);
  ASSERT_TRUE(run.last.arrived);
  EXPECT_GT(run.steps, 16.0 / 0.5 / 0.04 * 0.9) << "arrived without driving the loop";
  EXPECT_LT((Eigen::Vector2d(run.base.x(), run.base.y())).norm(), 0.01);
}

TEST(RouteFollowingLaw, TurnsInPlaceTowardARouteBehind) {
  RouteFollowingLaw law;
  const auto c = law.compute(straight(5.0, 0.5), {0.0, 0.0, M_PI}, 0, 0.0, 0.0);
  EXPECT_EQ(c.v, 0.0);
  EXPECT_GT(std::abs(c.omega), 0.0);
  EXPECT_NEAR(std::abs(c.heading), M_PI, 1e-12);
}

TEST(RouteFollowingLaw, RefusesBadInput) {
  RouteFollowingParams p;
  p.minSpeed = 2.0; // above speed
  EXPECT_THROW(RouteFollowingLaw{p}, InvalidInput);
  p = {};
  p.lookahead = NAN;
  EXPECT_THROW(RouteFollowingLaw{p}, InvalidInput);
  RouteFollowingLaw law;
  EXPECT_THROW(law.compute({{0, 0}, {0, 0}}, {0, 0, 0}, 0, 0.0, 0.0), InvalidInput);
  EXPECT_THROW(law.compute({{0, 0}, {NAN, 0}}, {0, 0, 0}, 0, 0.0, 0.0), InvalidInput);
  EXPECT_THROW(law.compute(straight(2, 1), {INFINITY, 0, 0}, 0, 0.0, 0.0), InvalidInput);
  EXPECT_THROW(law.compute(straight(2, 1), {0, 0, 0}, 5, 0.0, 0.0), InvalidInput);
  EXPECT_THROW(law.compute(straight(2, 1), {0, 0, 0}, 0, -1.0, 0.0), InvalidInput);
}
