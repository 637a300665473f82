#include "vmserv/control/estimate_gate.hpp"

#include <cmath>

namespace vmserv {

namespace {
// The estimation noise grows with the distance to the goal (fewer of the desired image's points,
// seen from farther): the margin grows by this share of |X| ...
constexpr double kRelative = 0.2;
// ... and this many refused estimates in a row, each within the margin of the one before, replace
// the reference.
constexpr int kAgreeingSteps = 10;
} // namespace

bool EstimateGate::accept(const Vector6 &X) {
  if (m_params.margin <= 0.0 || !m_haveReference)
    return anchor(X);
  m_lastJump = (X - m_reference).norm();
  m_lastBound = noise(m_reference) + 2.0 * m_motion;
  if (m_lastJump <= m_lastBound)
    return anchor(X);
  // refused; estimates that agree among themselves while the camera holds still, for a while,
  // say that the reference was the wrong one
  const bool agrees = m_refused > 0 && (X - m_lastRefused).norm() <= noise(X);
  m_refused = agrees ? m_refused + 1 : 1;
  m_lastRefused = X;
  if (m_refused >= kAgreeingSteps)
    return anchor(X);
  return false;
}

double EstimateGate::noise(const Vector6 &X) const {
  return m_params.margin + kRelative * X.norm();
}

bool EstimateGate::anchor(const Vector6 &X) {
  m_reference = X;
  m_haveReference = true;
  m_motion = 0.0;
  m_refused = 0;
  return true;
}

void EstimateGate::commanded(const Vector6 &twist, double dt) {
  if (!m_haveReference || !twist.allFinite())
    return;
  const double v = twist.head<3>().norm(), w = twist.tail<3>().norm();
  m_motion += (v / m_params.planeDistance + w * (1.0 + m_reference.head<3>().norm())) * dt;
}

} // namespace vmserv
