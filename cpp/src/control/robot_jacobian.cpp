#include "vmserv/control/robot_jacobian.hpp"

#include "vmserv/control/interaction.hpp"

#include <algorithm>
#include <cmath>

namespace vmserv {

RobotJacobian::RobotJacobian(const Eigen::Matrix<double, 6, 6> &cVe, const Eigen::MatrixXd &eJe,
                             const Eigen::VectorXd &qdotMax)
    : m_cVe(cVe)
    , m_eJe(eJe)
    , m_qdotMax(qdotMax) {
  if (eJe.rows() != 6 || eJe.cols() < 1 || eJe.cols() > 6)
    throw InvalidInput("robot Jacobian: eJe must be 6 x k with 1 <= k <= 6");
  if (qdotMax.size() != eJe.cols())
    throw InvalidInput("robot Jacobian: qdot_max must have one bound per column of eJe");
  if (!cVe.allFinite() || !eJe.allFinite() || !qdotMax.allFinite())
    throw InvalidInput("robot Jacobian: cVe, eJe and qdot_max must be finite");
  if ((qdotMax.array() <= 0.0).any())
    throw InvalidInput("robot Jacobian: every bound of qdot_max must be positive");
  const Eigen::Matrix3d R = cVe.topLeftCorner<3, 3>();
  if ((R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff() > 1e-6 ||
      (cVe.bottomRightCorner<3, 3>() - R).cwiseAbs().maxCoeff() > 1e-9 ||
      cVe.bottomLeftCorner<3, 3>().cwiseAbs().maxCoeff() > 1e-9)
    throw InvalidInput("robot Jacobian: cVe must be a velocity twist matrix [R, [t]x R; 0, R]");
  m_J = cVe * eJe;
}

Eigen::Matrix4d RobotJacobian::cMe() const {
  const Eigen::Matrix3d R = m_cVe.topLeftCorner<3, 3>();
  const Eigen::Matrix3d tx = m_cVe.topRightCorner<3, 3>() * R.transpose();
  Eigen::Matrix4d M = Eigen::Matrix4d::Identity();
  M.topLeftCorner<3, 3>() = R;
  M.topRightCorner<3, 1>() << tx(2, 1), tx(0, 2), tx(1, 0);
  return M;
}

bool RobotJacobian::isUnicycle() const {
  if (m_eJe.cols() != 2)
    return false;
  Eigen::Matrix<double, 6, 2> u = Eigen::Matrix<double, 6, 2>::Zero();
  u(0, 0) = 1.0;
  u(5, 1) = 1.0;
  return (m_eJe - u).cwiseAbs().maxCoeff() < 1e-12;
}

Eigen::VectorXd RobotJacobian::descend(const Eigen::MatrixXd &L, const Eigen::VectorXd &g, double eps,
                                       double &cond) const {
  return -eps * pseudoInverse(L * m_J, cond) * g;
}

Eigen::VectorXd RobotJacobian::project(const Vector6 &T) const {
  double cond = 0.0;
  return pseudoInverse(m_J, cond) * T;
}

Vector6 RobotJacobian::twist(const Eigen::VectorXd &qdot) const {
  return m_J * qdot;
}

double RobotJacobian::saturate(Eigen::VectorXd &qdot) const {
  if (!qdot.allFinite()) {
    qdot.setZero();
    return 0.0;
  }
  double scale = 1.0;
  for (Eigen::Index i = 0; i < qdot.size(); ++i)
    if (std::abs(qdot(i)) > m_qdotMax(i))
      scale = std::min(scale, m_qdotMax(i) / std::abs(qdot(i)));
  qdot *= scale;
  return scale;
}

} // namespace vmserv
