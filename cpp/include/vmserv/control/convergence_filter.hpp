#pragma once
/** \file convergence_filter.hpp
 *  \brief The convergence test of every law at the desired image: the partial pose X = [t/d,
 *  theta u] to it, exponentially filtered, below the translation and rotation thresholds for a
 *  number of consecutive steps; then converged for good.
 */
#include "vmserv/types.hpp"

namespace vmserv {

/** \brief The parameters of the convergence test. */
struct ConvergenceFilterParams {
  double planeDistance = 0.8;         ///< d [m]: the translation error is |t/d| d
  double convergedTranslation = 1e-3; ///< translation error under which it is at the goal [m]
  double convergedRotationDeg = 0.1;  ///< theta under which it is at the goal [deg]
  int convergedSteps = 10;            ///< consecutive steps below both thresholds
  double weight = 0.3;                ///< exponential filter weight of a new X
};

/** \brief The filtered X and the count of steps below the thresholds. */
class ConvergenceFilter {
public:
  explicit ConvergenceFilter(const ConvergenceFilterParams &params = {})
      : m_params(params) {}

  /** \brief Filters \p X and counts the steps below the thresholds; true once converged (and
   *  then for good). */
  bool converges(const Vector6 &X);
  bool converged() const { return m_converged; }
  /** \brief The filtered X of the test. */
  const Vector6 &filtered() const { return m_filteredX; }

private:
  ConvergenceFilterParams m_params;
  Vector6 m_filteredX = Vector6::Zero();
  bool m_haveFiltered = false;
  int m_belowThreshold = 0;
  bool m_converged = false;
};

} // namespace vmserv
