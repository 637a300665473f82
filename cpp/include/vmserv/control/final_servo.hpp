#pragma once
/** \file final_servo.hpp
 *  \brief The final hybrid servo (Section III.B, desired position convergence): once enough points
 *  of the desired image are visible, the camera is servoed on X = [t/d, theta u] to it,
 *  T = -lambda [d t/d, theta u], an exponential decrease of X (the convergence test is
 *  ConvergenceFilter's).
 */
#include "vmserv/types.hpp"

namespace vmserv {

/** \brief The parameters of the final servo. */
struct FinalServoParams {
  double gain = 1.0;          ///< lambda [1/s]
  double planeDistance = 0.8; ///< d [m]
};

/** \brief The final servo. */
class FinalServo {
public:
  explicit FinalServo(const FinalServoParams &params = {})
      : m_params(params) {}

  /** \brief The twist [v, w] (m/s, rad/s) driving X to zero. */
  Vector6 twist(const Vector6 &X) const;

private:
  FinalServoParams m_params;
};

} // namespace vmserv
