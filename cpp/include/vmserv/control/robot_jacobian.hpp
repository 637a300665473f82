#pragma once
/** \file robot_jacobian.hpp
 *  \brief The robot Jacobian J = cVe eJe (6 x k) of a robot that moves its camera along k degrees
 *  of freedom only (ViSP's vpServo form L cVe eJe): a camera-frame law is solved on the robot's
 *  velocities qdot, whose camera twist J qdot the robot can always execute.
 */
#include "vmserv/types.hpp"

#include <Eigen/Dense>

namespace vmserv {

/** \brief What a robot's velocities qdot are, which decides its laws. */
enum class RobotKind {
  Generic,  ///< any eJe: the laws' camera twists are solved on qdot
  Unicycle, ///< a wheeled base, qdot = (v along x_e, omega about z_e): it drives, then turns in place
};

/** \brief J = cVe eJe, the velocity bounds of qdot, and the maps between qdot and camera twists. */
class RobotJacobian {
public:
  /** \brief From \p cVe (6 x 6, the camera's velocity twist matrix from the robot frame e),
   *  \p eJe (6 x k, 1 <= k <= 6), \p qdotMax (k, the largest |qdot_i|, positive) and the robot's
   *  \p kind. Throws InvalidInput on bad sizes, non-finite values, a non-positive bound, or a
   *  unicycle whose eJe is not the unicycle's [e_vx, e_wz] (6 x 2). */
  RobotJacobian(const Eigen::Matrix<double, 6, 6> &cVe, const Eigen::MatrixXd &eJe,
                const Eigen::VectorXd &qdotMax, RobotKind kind = RobotKind::Generic);

  /** \brief The number k of controllable degrees of freedom. */
  int dof() const { return static_cast<int>(m_J.cols()); }
  /** \brief J = cVe eJe (6 x k). */
  const Eigen::MatrixXd &jacobian() const { return m_J; }
  const Eigen::Matrix<double, 6, 6> &cVe() const { return m_cVe; }
  const Eigen::MatrixXd &eJe() const { return m_eJe; }
  const Eigen::VectorXd &qdotMax() const { return m_qdotMax; }
  /** \brief cMe recovered from cVe = [R, [t]x R; 0, R]. */
  Eigen::Matrix4d cMe() const;
  /** \brief The robot's kind, as given. */
  RobotKind kind() const { return m_kind; }

  /** \brief qdot = -eps (L J)^+ g for a law -eps L^+ g on features with interaction matrix
   *  \p L (m x 6) and gradient \p g (m); \p cond receives cond(L J). */
  Eigen::VectorXd descend(const Eigen::MatrixXd &L, const Eigen::VectorXd &g, double eps, double &cond) const;
  /** \brief The least-squares qdot = J^+ T of a camera twist \p T. */
  Eigen::VectorXd project(const Vector6 &T) const;
  /** \brief The camera twist J qdot (exactly what the robot executes). */
  Vector6 twist(const Eigen::VectorXd &qdot) const;
  /** \brief Scales the whole \p qdot so that |qdot_i| <= qdotMax_i, direction kept; returns the
   *  scale (1 if within bounds, 0 with qdot zeroed if it is not finite). */
  double saturate(Eigen::VectorXd &qdot) const;

private:
  Eigen::Matrix<double, 6, 6> m_cVe;
  Eigen::MatrixXd m_eJe;
  Eigen::MatrixXd m_J;
  Eigen::VectorXd m_qdotMax;
  RobotKind m_kind;
};

} // namespace vmserv
