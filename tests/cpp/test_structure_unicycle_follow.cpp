// The unicycle's view-following law (the potential stage of a forward-looking base on a path with
// structure) in closed loop on exact unicycle kinematics: from a view ahead of the base, turned and
// offset sideways, the base ends at that view's heading and distance, its sideways offset reduced
// while it moved; never a sideways command (the law gives only v and omega).
#include "vmserv/control/robot_jacobian.hpp"
#include "vmserv/control/unicycle_final_law.hpp"
#include "vmserv/geometry/collineation.hpp"
#include "vmserv/sim/unicycle_base.hpp"

#include <gtest/gtest.h>

#include <cmath>

using namespace vmserv;

namespace {

// A forward-looking camera 0.5 m above the axle, looking along the base's +x, 10 degrees down.
Pose forwardMount() {
  const double p = 10.0 * M_PI / 180.0;
  Pose eMc = Pose::Identity();
  // camera axes in e: x = -y_e, z = (cos p, 0, -sin p), y = z x x
  const Eigen::Vector3d x(0.0, -1.0, 0.0), z(std::cos(p), 0.0, -std::sin(p));
  eMc.block<3, 1>(0, 0) = x;
  eMc.block<3, 1>(0, 1) = z.cross(x);
  eMc.block<3, 1>(0, 2) = z;
  eMc(2, 3) = 0.5;
  return eMc;
}

} // namespace

TEST(UnicycleFollowLaw, ReachesTheViewsHeadingAndDistanceAndShrinksTheOffset) {
  const Pose eMc = forwardMount();
  const RobotJacobian rj(velocityTwistMatrix(eMc.inverse()), UnicycleBase::eJe(), Eigen::Vector2d(0.1, 0.4),
                         RobotKind::Unicycle);
  const double d = 0.8;
  const UnicycleFinalLaw law({1.0, d, 5e-4, 1e-3});
  // the view: 0.3 m ahead, 0.06 m to the left, turned 20 degrees left
  const UnicycleBase view(0.3, 0.06, 20.0 * M_PI / 180.0);
  UnicycleBase base(0.0, 0.0, 0.0);
  double worstHeading = 0.0;
  for (int k = 0; k < 400; ++k) {
    const Pose cMcv = (base.pose() * eMc).inverse() * (view.pose() * eMc);
    Vector6 X;
    X.head<3>() = -cMcv.topRightCorner<3, 1>() / d;
    X.tail<3>() = -thetaU(cMcv.topLeftCorner<3, 3>());
    Eigen::VectorXd q = law.followVelocity(X, rj);
    ASSERT_TRUE(q.allFinite());
    rj.saturate(q);
    base.applyVelocity(q(0), q(1), 0.04);
    worstHeading = std::max(worstHeading, std::abs(base.theta()));
  }
  const Pose eMv = base.pose().inverse() * view.pose();
  EXPECT_LT(std::abs(std::atan2(eMv(1, 0), eMv(0, 0))), 1e-3); // the view's heading
  EXPECT_LT(std::abs(eMv(0, 3)), 1e-3);                        // at its distance along the axis
  EXPECT_LT(std::abs(eMv(1, 3)), 0.5 * 0.06);                  // the sideways offset reduced
  EXPECT_LT(worstHeading, 25.0 * M_PI / 180.0);                // it never turned far from the view's heading
}
