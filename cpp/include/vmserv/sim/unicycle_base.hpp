#pragma once
/** \file unicycle_base.hpp
 *  \brief The kinematics of a differential-drive base: (v, omega) applied at its axle's centre
 *  for dt seconds, integrated as ViSP's vpSimulatorPioneer does (x += v cos(theta) dt,
 *  y += v sin(theta) dt, then theta += omega dt).
 */
#include "vmserv/geometry/pose.hpp"
#include "vmserv/types.hpp"

#include <Eigen/Dense>

namespace vmserv {

/** \brief A unicycle on the floor z = 0: its frame e has x forward, z up, origin at the axle's centre. */
class UnicycleBase {
public:
  /** \brief A base at (x, y) [m] with heading theta [rad] about the world's z. */
  explicit UnicycleBase(double x = 0.0, double y = 0.0, double theta = 0.0);

  /** \brief Applies (v [m/s], omega [rad/s]) for dt >= 0 seconds; throws InvalidInput on
   *  non-finite values or dt < 0. */
  void applyVelocity(double v, double omega, double dt);
  /** \brief Puts the base at (x, y, theta). */
  void setState(double x, double y, double theta);

  double x() const { return m_x; }
  double y() const { return m_y; }
  double theta() const { return m_theta; }
  /** \brief wMe, the base frame in the world. */
  Pose pose() const;
  /** \brief eJe (6 x 2): the base-frame twist [v 0 0 0 0 omega] of qdot = (v, omega). */
  static Eigen::Matrix<double, 6, 2> eJe();

private:
  double m_x, m_y, m_theta;
};

/** \brief The velocity twist matrix aVb (6 x 6) of the pose aMb: [R, [t]x R; 0, R]. Throws
 *  InvalidInput unless aMb is rigid and the result finite. */
Eigen::Matrix<double, 6, 6> velocityTwistMatrix(const Pose &aMb);

} // namespace vmserv
