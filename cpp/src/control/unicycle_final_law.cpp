#include "vmserv/control/unicycle_final_law.hpp"

#include <algorithm>
#include <cmath>

namespace vmserv {

namespace {

double wrapAngle(double a) {
  return std::atan2(std::sin(a), std::cos(a));
}

} // namespace

BaseGoal UnicycleFinalLaw::goal(const Vector6 &X, const Eigen::Matrix4d &cMe) const {
  // X = [-(c t c*)/d, -theta u(c R c*)]: c* (the desired camera) in the current camera c.
  Eigen::Matrix4d cMcd = Eigen::Matrix4d::Identity();
  const Eigen::Vector3d thetaU = -X.tail<3>();
  const double theta = thetaU.norm();
  if (theta > 0.0)
    cMcd.topLeftCorner<3, 3>() = Eigen::AngleAxisd(theta, thetaU / theta).toRotationMatrix();
  cMcd.topRightCorner<3, 1>() = -m_params.planeDistance * X.head<3>();
  const Eigen::Matrix4d eMed = cMe.inverse() * cMcd * cMe; // the mount is rigid: c*Me* = cMe
  BaseGoal g;
  g.x = eMed(0, 3);
  g.y = eMed(1, 3);
  g.heading = std::atan2(eMed(1, 0), eMed(0, 0));
  return g;
}

Eigen::VectorXd UnicycleFinalLaw::velocity(const Vector6 &X, const RobotJacobian &robot) {
  const BaseGoal g = goal(X, robot.cMe());
  const double rho = std::hypot(g.x, g.y);
  if (!m_reached && rho < m_params.reachedRadius) {
    m_reached = true;
  } else if (m_reached && rho > m_params.leaveRadius) {
    m_reached = false;
    m_visits = std::min(m_visits + 1, kFreshVisits);
  }
  const double k = m_params.gain;
  Eigen::VectorXd qdot(2);
  if (m_reached) {
    qdot << 0.0, k * g.heading;
    return qdot;
  }
  double alpha = std::atan2(g.y, g.x), sign = 1.0;
  if (std::abs(alpha) > M_PI / 2) { // the goal is behind: back toward it
    alpha = wrapAngle(alpha - M_PI);
    sign = -1.0;
  }
  qdot << sign * k * rho * std::cos(alpha), 2.0 * k * alpha;
  return qdot;
}

Eigen::VectorXd UnicycleFinalLaw::followVelocity(const Vector6 &X, const RobotJacobian &robot) const {
  const BaseGoal g = goal(X, robot.cMe());
  const double k = m_params.gain, d = m_params.planeDistance;
  const double v = k * g.x;
  Eigen::VectorXd qdot(2);
  qdot << v, k * g.heading + k * v * g.y / (d * d);
  return qdot;
}

} // namespace vmserv
