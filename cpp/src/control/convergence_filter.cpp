#include "vmserv/control/convergence_filter.hpp"

#include <cmath>

namespace vmserv {

bool ConvergenceFilter::converges(const Vector6 &X) {
  const double w = m_params.weight;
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
