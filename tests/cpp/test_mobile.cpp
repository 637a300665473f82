// The mobile base: its kinematics against ViSP's vpSimulatorPioneer, the robot Jacobian's laws
// (J = identity is today's 6-DOF law; a unicycle's J gives feasible twists that lower the
// potential), and the unicycle's final law in closed loop on exact kinematics.
#include "vmserv/control/interaction.hpp"
#include "vmserv/control/potential.hpp"
#include "vmserv/control/progress_monitor.hpp"
#include "vmserv/control/robot_jacobian.hpp"
#include "vmserv/control/unicycle_final_law.hpp"
#include "vmserv/control/visibility_potential_law.hpp"
#include "vmserv/geometry/collineation.hpp"
#include "vmserv/sim/unicycle_base.hpp"

#include <gtest/gtest.h>
#include <visp3/core/vpExponentialMap.h>
#include <visp3/robot/vpSimulatorPioneer.h>

#include <cmath>
#include <random>

using namespace vmserv;

namespace {

// An upward-looking camera 0.3 m above the axle's centre: its +y is the base's forward x_e.
Pose upwardMount() {
  Pose eMc = Pose::Identity();
  eMc.topLeftCorner<3, 3>() << 0, 1, 0, //
      -1, 0, 0,                         //
      0, 0, 1;
  eMc(2, 3) = 0.3;
  return eMc;
}

// X = [t/d, theta u] from a camera on \p base to the same camera on \p goal (exact kinematics).
Vector6 visualError(const UnicycleBase &base, const UnicycleBase &goal, const Pose &eMc, double d) {
  const Pose cMcd = (base.pose() * eMc).inverse() * (goal.pose() * eMc);
  Vector6 X;
  X.head<3>() = -cMcd.topRightCorner<3, 1>() / d;
  X.tail<3>() = -thetaU(cMcd.topLeftCorner<3, 3>());
  return X;
}

Pose expmap(const Vector6 &v, double dt) {
  vpColVector vv(6);
  for (int i = 0; i < 6; ++i)
    vv[i] = v(i);
  return fromVisp(vpExponentialMap::direct(vv, dt));
}

} // namespace

TEST(UnicycleBase, SameTrajectoryAsVispSimulatorPioneer) {
  vpSimulatorPioneer pioneer;
  const double dt = 0.04;
  pioneer.setSamplingTime(dt);
  pioneer.setMaxTranslationVelocity(10.0);
  pioneer.setMaxRotationVelocity(10.0);
  const Pose cMe = fromVisp(pioneer.get_cMe());
  vpHomogeneousMatrix wMc;
  pioneer.getPosition(wMc);
  const Pose wMe0 = fromVisp(wMc) * cMe;
  UnicycleBase base(wMe0(0, 3), wMe0(1, 3), std::atan2(wMe0(1, 0), wMe0(0, 0)));
  ASSERT_LT((base.pose() - wMe0).cwiseAbs().maxCoeff(), 1e-9);
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> uv(-0.5, 0.8), uw(-1.2, 1.2);
  double worst = 0.0, travelled = 0.0;
  for (int k = 0; k < 400; ++k) {
    const double v = uv(rng), w = uw(rng);
    vpColVector q(2);
    q[0] = v;
    q[1] = w;
    pioneer.setVelocity(vpRobot::ARTICULAR_FRAME, q);
    base.applyVelocity(v, w, dt);
    travelled += std::abs(v) * dt;
    pioneer.getPosition(wMc);
    const Pose wMe = fromVisp(wMc) * cMe;
    worst = std::max(worst, (wMe - base.pose()).cwiseAbs().maxCoeff());
  }
  EXPECT_GT(travelled, 3.0);
  EXPECT_LT(worst, 1e-6);
}

TEST(UnicycleBase, JacobianIsVispPioneers) {
  vpSimulatorPioneer pioneer;
  vpMatrix J;
  pioneer.get_eJe(J);
  ASSERT_EQ(J.getRows(), 6u);
  ASSERT_EQ(J.getCols(), 2u);
  const Eigen::Matrix<double, 6, 2> mine = UnicycleBase::eJe();
  for (int r = 0; r < 6; ++r)
    for (int c = 0; c < 2; ++c)
      EXPECT_EQ(mine(r, c), J[r][c]);
  // The velocity twist matrix matches ViSP's for the Pioneer's own camera mount.
  const vpVelocityTwistMatrix V = pioneer.get_cVe();
  const Eigen::Matrix<double, 6, 6> mineV = velocityTwistMatrix(fromVisp(pioneer.get_cMe()));
  for (int r = 0; r < 6; ++r)
    for (int c = 0; c < 6; ++c)
      EXPECT_NEAR(mineV(r, c), V[r][c], 1e-12);
  // ViSP's Pioneer Jacobian is the unicycle's: accepted as one, its kind kept
  const RobotJacobian rj(mineV, mine, Eigen::Vector2d(1.0, 1.0), RobotKind::Unicycle);
  EXPECT_EQ(rj.kind(), RobotKind::Unicycle);
  EXPECT_EQ(RobotJacobian(mineV, mine, Eigen::Vector2d(1.0, 1.0)).kind(), RobotKind::Generic);
  // a unicycle's kind with another eJe (swapped columns, a third column) is refused
  EXPECT_THROW(RobotJacobian(mineV, Eigen::MatrixXd(mine.rowwise().reverse()), Eigen::Vector2d(1.0, 1.0),
                             RobotKind::Unicycle),
               InvalidInput);
  EXPECT_THROW(RobotJacobian(mineV, Eigen::MatrixXd::Identity(6, 3), Eigen::Vector3d(1.0, 1.0, 1.0),
                             RobotKind::Unicycle),
               InvalidInput);
  EXPECT_LT((rj.cMe() - fromVisp(pioneer.get_cMe())).cwiseAbs().maxCoeff(), 1e-12);
}

namespace {

// Points on a ceiling 2.1 m above an upward camera, some outside the image: their pixels, metric
// coordinates and the law's inputs.
struct CeilingFeatures {
  Eigen::Matrix<double, Eigen::Dynamic, 3> cP; // points in the camera frame
};

Points2 project(const CameraIntrinsics &cam, const Eigen::Matrix<double, Eigen::Dynamic, 3> &cP) {
  Points2 m(cP.rows(), 2);
  for (Eigen::Index j = 0; j < cP.rows(); ++j)
    m.row(j) << cP(j, 0) / cP(j, 2), cP(j, 1) / cP(j, 2);
  return cam.toPixels(m);
}

} // namespace

TEST(RobotJacobian, IdentityGivesTheSixDofLaw) {
  CameraIntrinsics cam;
  const VisibilityPotential free = VisibilityPotential::freeArea(cam.width, cam.height, 20.0);
  PotentialLawParams lp;
  lp.mode = ControlMode::Paper;
  lp.planeDistance = 2.1;
  const VisibilityPotentialLaw law(free, cam, lp);
  Eigen::Matrix<double, Eigen::Dynamic, 3> cP(5, 3);
  cP << 2.5, 0.3, 2.1, 2.8, -0.4, 2.1, 3.1, 0.1, 2.1, 0.2, 0.2, 2.1, 2.2, 1.9, 2.1;
  const Points2 px = project(cam, cP);
  Eigen::VectorXd g;
  const double V = law.potential(px, g);
  ASSERT_GT(V, 0.0);
  const Eigen::MatrixXd L = interactionMatrix(cam.toMetric(px), Eigen::VectorXd::Ones(5), 2.1);
  double c1 = 0.0, c2 = 0.0;
  const Vector6 today = law.twist(L, g, ViewToImage{}, c1);
  const RobotJacobian identity(Eigen::Matrix<double, 6, 6>::Identity(), Eigen::MatrixXd::Identity(6, 6),
                               Eigen::VectorXd::Constant(6, 1e9));
  const Vector6 viaJ = identity.twist(identity.descend(L, g, lp.eps, c2));
  EXPECT_LT((today - viaJ).cwiseAbs().maxCoeff(), 1e-12 * (1.0 + today.norm()));
  EXPECT_NEAR(c1, c2, 1e-9 * c1);
}

TEST(RobotJacobian, UnicycleTwistIsFeasibleAndLowersThePotential) {
  CameraIntrinsics cam;
  const VisibilityPotential free = VisibilityPotential::freeArea(cam.width, cam.height, 20.0);
  PotentialLawParams lp;
  lp.planeDistance = 2.1;
  const VisibilityPotentialLaw law(free, cam, lp);
  const Pose eMc = upwardMount();
  const RobotJacobian rj(velocityTwistMatrix(eMc.inverse()), UnicycleBase::eJe(), Eigen::Vector2d(0.3, 0.6));
  // Points ahead of the base and to its left, beyond the image's top border and its left.
  Eigen::Matrix<double, Eigen::Dynamic, 3> cP(6, 3);
  cP << -0.6, -2.8, 2.1, -0.9, -3.0, 2.1, -0.3, -3.3, 2.1, -1.2, -2.5, 2.1, 0.0, -2.9, 2.1, -0.8, -3.5, 2.1;
  Points2 px = project(cam, cP);
  Eigen::VectorXd g;
  const double V0 = law.potential(px, g);
  ASSERT_GT(V0, 0.0);
  double V = V0;
  Pose c0Mc = Pose::Identity();
  for (int k = 0; k < 50; ++k) {
    const Eigen::MatrixXd L = interactionMatrix(cam.toMetric(px), Eigen::VectorXd::Ones(cP.rows()), 2.1);
    double cond = 0.0;
    Eigen::VectorXd qdot = rj.descend(L, g, lp.eps, cond);
    rj.saturate(qdot);
    ASSERT_LE(std::abs(qdot(0)), 0.3 + 1e-12);
    ASSERT_LE(std::abs(qdot(1)), 0.6 + 1e-12);
    const Vector6 T = rj.twist(qdot);
    // No sideways, vertical or tilting motion of the base: e's twist is (v, 0, 0, 0, 0, omega).
    const Vector6 eT = velocityTwistMatrix(eMc) * T;
    EXPECT_LT(std::abs(eT(1)) + std::abs(eT(2)) + std::abs(eT(3)) + std::abs(eT(4)), 1e-12);
    EXPECT_NEAR(eT(0), qdot(0), 1e-12);
    EXPECT_NEAR(eT(5), qdot(1), 1e-12);
    // Move the camera exactly and re-project the (fixed) points.
    const Pose step = expmap(T, 0.04);
    c0Mc = c0Mc * step;
    const Pose cMc0 = c0Mc.inverse();
    Eigen::Matrix<double, Eigen::Dynamic, 3> now(cP.rows(), 3);
    for (Eigen::Index j = 0; j < cP.rows(); ++j)
      now.row(j) =
          (cMc0.topLeftCorner<3, 3>() * cP.row(j).transpose() + cMc0.topRightCorner<3, 1>()).transpose();
    px = project(cam, now);
    const double Vn = law.potential(px, g);
    EXPECT_LE(Vn, V + 1e-12) << "step " << k;
    V = Vn;
  }
  EXPECT_LT(V, 0.8 * V0);
}

TEST(UnicycleFinalLaw, GoalFromTheVisualError) {
  const Pose eMc = upwardMount(), cMe = eMc.inverse();
  const UnicycleBase cur(1.0, 2.0, 0.3), goal(1.4, 1.7, 1.2);
  const double d = 2.1;
  const Vector6 X = visualError(cur, goal, eMc, d);
  const UnicycleFinalLaw law({1.0, d, 5e-3, 1e-2});
  const BaseGoal g = law.goal(X, cMe);
  const Pose eMed = cur.pose().inverse() * goal.pose();
  EXPECT_NEAR(g.x, eMed(0, 3), 1e-12);
  EXPECT_NEAR(g.y, eMed(1, 3), 1e-12);
  EXPECT_NEAR(g.heading, 0.9, 1e-12);
}

TEST(UnicycleFinalLaw, DrivesABaseToItsGoalIncludingOneBehindIt) {
  const Pose eMc = upwardMount();
  const RobotJacobian rj(velocityTwistMatrix(eMc.inverse()), UnicycleBase::eJe(), Eigen::Vector2d(0.3, 0.6));
  const double d = 2.1;
  for (const Eigen::Vector3d &start :
       {Eigen::Vector3d(0.5, 0.4, 0.2), Eigen::Vector3d(-0.6, 0.1, 2.5), Eigen::Vector3d(0.02, 0.3, -1.4)}) {
    UnicycleBase base(start.x(), start.y(), start.z());
    const UnicycleBase goal(0.0, 0.0, 0.0);
    UnicycleFinalLaw law({1.0, d, 5e-4, 1e-3});
    for (int k = 0; k < 3000; ++k) {
      const Vector6 X = visualError(base, goal, eMc, d);
      Eigen::VectorXd q = law.velocity(X, rj);
      ASSERT_TRUE(q.allFinite());
      rj.saturate(q);
      base.applyVelocity(q(0), q(1), 0.04);
    }
    EXPECT_LT(std::hypot(base.x(), base.y()), 1e-3) << start.transpose();
    EXPECT_LT(std::abs(std::atan2(std::sin(base.theta()), std::cos(base.theta()))), 1e-3)
        << start.transpose();
  }
}

// A base nearly on its goal's heading is pushed 3 cm sideways (as an estimate moved by an occluder
// crossing the goal view would): it drives back and turns again, 90 degrees and then the slow
// exponential tail, longer than the 6 s stall time from the earlier turn's best heading error.
// Judged on that best, the stall test stopped it; as a later stage, it reaches its goal.
TEST(UnicycleFinalLaw, APushedBaseDrivesBackWithoutStallingThenItsVisitsStopCounting) {
  const Pose eMc = upwardMount();
  const RobotJacobian rj(velocityTwistMatrix(eMc.inverse()), UnicycleBase::eJe(), Eigen::Vector2d(0.3, 0.6));
  const double d = 2.1, dt = 0.04, stallTime = 6.0;
  const UnicycleBase goal(0.0, 0.0, 0.0);
  UnicycleBase base(0.3, 0.2, 0.5);
  UnicycleFinalLaw law({1.0, d, 5e-4, 1e-3});
  ProgressMonitor monitor, stageBlind; // the stage as the law numbers it / without its visits
  int pushes = 0;
  for (int k = 0; k < 4000; ++k) {
    const Vector6 X = visualError(base, goal, eMc, d);
    Eigen::VectorXd q = law.velocity(X, rj);
    const BaseGoal g = law.goal(X, rj.cMe());
    const double metric = law.turningInPlace() ? std::abs(g.heading) : std::hypot(g.x, g.y);
    if (pushes == 1 && std::hypot(g.x, g.y) < 1e-3 && std::abs(g.heading) < 1e-3)
      break; // arrived again
    monitor.record(law.stage(), metric, dt, stallTime);
    stageBlind.record(law.turningInPlace() ? 1 : 0, metric, dt, stallTime);
    ASSERT_FALSE(monitor.stalled) << "step " << k << ", push " << pushes;
    if (law.turningInPlace() && std::abs(g.heading) < 1e-3 && pushes < 1) {
      base = UnicycleBase(base.x() - 0.03 * std::sin(base.theta()), base.y() + 0.03 * std::cos(base.theta()),
                          base.theta());
      ++pushes;
      continue;
    }
    rj.saturate(q);
    base.applyVelocity(q(0), q(1), dt);
  }
  EXPECT_EQ(pushes, 1);
  EXPECT_EQ(law.stage(), 3);       // the second turn in place
  EXPECT_TRUE(stageBlind.stalled); // the earlier rule would have stopped the base on its way back
  EXPECT_LT(std::hypot(base.x(), base.y()), 1e-3);
  EXPECT_LT(std::abs(base.theta()), 1e-3);

  // Pushed again and again, the visits stop counting at kFreshVisits.
  for (int push = 0; push < 6; ++push) {
    for (int k = 0; k < 600; ++k) {
      const Vector6 X = visualError(base, goal, eMc, d);
      Eigen::VectorXd q = law.velocity(X, rj);
      rj.saturate(q);
      base.applyVelocity(q(0), q(1), dt);
    }
    base = UnicycleBase(base.x() + 0.02, base.y(), base.theta());
  }
  EXPECT_EQ(law.stage() / 2, UnicycleFinalLaw::kFreshVisits);
}
