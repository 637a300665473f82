#include "vmserv/control/robot_jacobian.hpp"

#include "vmserv/control/interaction.hpp"

#include <algorithm>
#include <cmath>

namespace vmserv {

RobotJacobian::RobotJacobian(const Eigen::Matrix<double, 6, 6> &cVe, const Eigen::MatrixXd &eJe,
                             const Eigen::VectorXd &qdotMax, RobotKind kind)
    : m_cVe(cVe)
    , m_eJe(eJe)
    , m_qdotMax(qdotMax)
    , m_kind(kind) {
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
  if (kind == RobotKind::Unicycle) {
    Eigen::Matrix<double, 6, 2> unicycle = Eigen::Matrix<double, 6, 2>::Zero();
    unicycle(0, 0) = 1.0;
    unicycle(5, 1) = 1.0;
    if (eJe.cols() != 2 || (eJe - unicycle).cwiseAbs().maxCoeff() > 1e-12)
      throw InvalidInput("robot Jacobian: a unicycle's eJe must be [e_vx, e_wz], the 6 x 2 matrix with "
                         "eJe(0, 0) = eJe(5, 1) = 1 and zeros elsewhere (qdot = (v, omega))");
  } else if (kind != RobotKind::Generic) {
    throw InvalidInput("robot Jacobian: unknown robot kind");
  }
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
