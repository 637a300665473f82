#include "vmserv/sim/unicycle_base.hpp"

#include "vmserv/geometry/pose.hpp"

#include <cmath>

namespace vmserv {

UnicycleBase::UnicycleBase(double x, double y, double theta) {
  setState(x, y, theta);
}

void UnicycleBase::setState(double x, double y, double theta) {
  if (!std::isfinite(x) || !std::isfinite(y) || !std::isfinite(theta))
    throw InvalidInput("unicycle base: the state must be finite");
  m_x = x;
  m_y = y;
  m_theta = theta;
}

void UnicycleBase::applyVelocity(double v, double omega, double dt) {
  if (!std::isfinite(v) || !std::isfinite(omega) || !std::isfinite(dt) || dt < 0.0)
    throw InvalidInput("unicycle base: (v, omega) must be finite and dt >= 0");
  const double x = m_x + v * std::cos(m_theta) * dt;
  const double y = m_y + v * std::sin(m_theta) * dt;
  const double theta = m_theta + omega * dt;
  if (!std::isfinite(x) || !std::isfinite(y) || !std::isfinite(theta))
    throw InvalidInput("unicycle base: (v, omega) for dt moves the state beyond the finite range "
                       "(v dt or omega dt too large); the state is unchanged");
  m_x = x;
  m_y = y;
  m_theta = theta;
}

Pose UnicycleBase::pose() const {
  Pose M = Pose::Identity();
  M.topLeftCorner<3, 3>() = Eigen::AngleAxisd(m_theta, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  M(0, 3) = m_x;
  M(1, 3) = m_y;
  return M;
}

Eigen::Matrix<double, 6, 2> UnicycleBase::eJe() {
  Eigen::Matrix<double, 6, 2> J = Eigen::Matrix<double, 6, 2>::Zero();
  J(0, 0) = 1.0;
  J(5, 1) = 1.0;
  return J;
}

Eigen::Matrix<double, 6, 6> velocityTwistMatrix(const Pose &aMb) {
  requireRigid(aMb, "aMb");
  const Eigen::Matrix3d R = aMb.topLeftCorner<3, 3>();
  const Eigen::Vector3d t = aMb.topRightCorner<3, 1>();
  Eigen::Matrix3d tx;
  tx << 0, -t.z(), t.y(), t.z(), 0, -t.x(), -t.y(), t.x(), 0;
  Eigen::Matrix<double, 6, 6> V = Eigen::Matrix<double, 6, 6>::Zero();
  V.topLeftCorner<3, 3>() = R;
  V.topRightCorner<3, 3>() = tx * R;
  V.bottomRightCorner<3, 3>() = R;
  if (!V.allFinite())
    throw InvalidInput("aMb: its translation is too large for a velocity twist matrix");
  return V;
}

} // namespace vmserv
