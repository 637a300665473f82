#pragma once
/** \file final_servo.hpp
 *  \brief The final hybrid servo (Section III.B, desired position convergence): once enough points
 *  of the desired image are visible, the camera is servoed on X = [t/d, theta u] to it,
 *  T = -lambda [d t/d, theta u], an exponential decrease of X; convergence is X, filtered, below
 *  the thresholds for a number of consecutive steps.
 */
#include "vmserv/types.hpp"

namespace vmserv {

/** \brief The parameters of the final servo. */
struct FinalServoParams {
  double gain = 1.0;                  ///< lambda [1/s]
  double planeDistance = 0.8;         ///< d [m]
  double convergedTranslation = 1e-3; ///< |t/d| * d under which it is at the goal [m]
  double convergedRotationDeg = 0.1;  ///< theta under which it is at the goal [deg]
  int convergedSteps = 10;            ///< consecutive steps below both thresholds
  double convergenceFilter = 0.3;     ///< exponential filter weight of a new X
};

/** \brief The final servo and its convergence test. */
class FinalServo {
public:
  explicit FinalServo(const FinalServoParams &params = {})
      : m_params(params) {}

  /** \brief The twist [v, w] (m/s, rad/s) driving X to zero. */
  Vector6 twist(const Vector6 &X) const;
  /** \brief Filters X and counts the steps below the thresholds; true once converged (and then
   *  for good). */
  bool converges(const Vector6 &X);
  bool converged() const { return m_converged; }
  /** \brief The filtered X of the test. */
  const Vector6 &filtered() const { return m_filteredX; }

private:
  FinalServoParams m_params;
  Vector6 m_filteredX = Vector6::Zero();
  bool m_haveFiltered = false;
  int m_belowThreshold = 0;
  bool m_converged = false;
};

} // namespace vmserv
