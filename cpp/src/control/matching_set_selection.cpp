#include "vmserv/control/matching_set_selection.hpp"

#include <algorithm>

namespace vmserv {

int MatchingSetSelection::iStar(const VisibleSet &visible) const {
  int iStar = -1;
  for (int i = 0; i < m_path.last(); ++i)
    if (visible.count(m_path.matchingSet(i)) >= m_params.nM)
      iStar = i;
  return iStar;
}

int MatchingSetSelection::attracted(int iStar) const {
  if (m_params.mode == ControlMode::Paper)
    return std::max(iStar, 0);
  return std::min(m_path.last() - 1, std::max(iStar + 1, m_state.reached + 1));
}

void MatchingSetSelection::recordPotential(int a, double V, bool allVisible) {
  SelectionState &s = m_state;
  if (s.potentialOf != a) {
    s.potentialOf = a;
    s.bestPotential = V;
    s.stepsWithoutDecrease = 0;
  } else if (V < s.bestPotential - 1e-3) {
    s.bestPotential = V;
    s.stepsWithoutDecrease = 0;
  } else {
    ++s.stepsWithoutDecrease;
  }
  if ((allVisible || s.stepsWithoutDecrease > m_params.breakSteps) && a < m_path.last() - 1) {
    s.reached = std::max(s.reached, a);
    s.stepsWithoutDecrease = 0;
  }
}

} // namespace vmserv
