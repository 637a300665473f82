#include "vmserv/control/final_servo.hpp"

#include <cmath>

namespace vmserv {

Vector6 FinalServo::twist(const Vector6 &X) const {
  Vector6 T;
  T.head<3>() = -m_params.gain * m_params.planeDistance * X.head<3>();
  T.tail<3>() = -m_params.gain * X.tail<3>();
  return T;
}

bool FinalServo::converges(const Vector6 &X) {
  const double w = m_params.convergenceFilter;
  m_filteredX = m_haveFiltered ? Vector6((1.0 - w) * m_filteredX + w * X) : X;
  m_haveFiltered = true;
  const double tErr = m_filteredX.head<3>().norm() * m_params.planeDistance;
  const double rErr = m_filteredX.tail<3>().norm() * 180.0 / M_PI;
  if (tErr < m_params.convergedTranslation && rErr < m_params.convergedRotationDeg)
    m_converged = ++m_belowThreshold >= m_params.convergedSteps;
  else
    m_belowThreshold = 0;
  return m_converged;
}

} // namespace vmserv
