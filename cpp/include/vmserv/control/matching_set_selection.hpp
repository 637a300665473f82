#pragma once
/** \file matching_set_selection.hpp
 *  \brief The choice of the matching set (Section III.B.4): i* = max i with card(V_i & M_i) >= N_M,
 *  the attracted set M_a (a = i* in the paper; a = i* + 1 by default, never back to a set already
 *  reached), and the stall breaker that moves the attracted set on once it is all visible or its
 *  potential stopped decreasing.
 */
#include "vmserv/control/controller.hpp"
#include "vmserv/control/visibility.hpp"

#include <limits>

namespace vmserv {

/** \brief The state of the selection along the motion. */
struct SelectionState {
  int reached = 0;      ///< default mode: the highest matching set considered reached
  int potentialOf = -1; ///< the set whose potential is being watched by the stall breaker
  double bestPotential = std::numeric_limits<double>::infinity(); ///< its lowest potential so far
  int stepsWithoutDecrease = 0;                                   ///< steps since that lowest value
};

/** \brief The parameters of the selection. */
struct SelectionParams {
  ControlMode mode = ControlMode::Default;
  int nM = 6;          ///< N_M
  int breakSteps = 40; ///< steps without a decrease of the potential before the set moves on
};

/** \brief i*, the attracted set and the stall breaker. */
class MatchingSetSelection {
public:
  MatchingSetSelection(const ImagePathData &path, const SelectionParams &params)
      : m_path(path)
      , m_params(params) {}

  /** \brief i* = max i in [0, N) with card(V & M_i) >= N_M; -1 if none. */
  int iStar(const VisibleSet &visible) const;
  /** \brief The index a of the attracted matching set M_a, in [0, N). */
  int attracted(int iStar) const;
  /** \brief The stall breaker (default mode): records the potential \p V of M_a; the set counts as
   *  reached when all of it is visible or V has not decreased (by 1e-3) for breakSteps steps. */
  void recordPotential(int a, double V, bool allVisible);
  const SelectionState &state() const { return m_state; }

private:
  const ImagePathData &m_path;
  SelectionParams m_params;
  SelectionState m_state;
};

} // namespace vmserv
