#pragma once
/** \file estimate_gate.hpp
 *  \brief The final stage's plausibility test of X = [t/d, theta u]: between two frames the camera
 *  moves as it was commanded, so X moves by about (|v| / d + |w| (1 + |t/d|)) dt. An estimate
 *  farther than twice that, plus a margin for the estimation noise (a constant and a fifth of
 *  |X|), from the last accepted one is refused: the view changed, not the camera (an occluder
 *  hiding most of the desired image's points, the KLT following its edge), and the robot holds
 *  still until an estimate agrees again. Ten refused estimates in a row that agree among
 *  themselves replace the reference (it was the wrong one).
 */
#include "vmserv/types.hpp"

namespace vmserv {

/** \brief The parameters of the test. */
struct EstimateGateParams {
  double margin = 0.02;       ///< the estimation noise allowed on top of the motion; 0: accept all
  double planeDistance = 0.8; ///< d [m]
};

/** \brief Accepts or refuses each new estimate of X against the last accepted one. */
class EstimateGate {
public:
  explicit EstimateGate(const EstimateGateParams &params = {})
      : m_params(params) {}

  /** \brief Whether \p X is consistent with the last accepted estimate and the motion commanded
   *  since; an accepted X becomes the reference. The first X is accepted. */
  bool accept(const Vector6 &X);
  /** \brief The camera twist [v, w] (m/s, rad/s) commanded for \p dt seconds after this step. */
  void commanded(const Vector6 &twist, double dt);
  /** \brief |X - reference| of the last test, and the bound it was held to. */
  double lastJump() const { return m_lastJump; }
  double lastBound() const { return m_lastBound; }

private:
  EstimateGateParams m_params;
  Vector6 m_reference = Vector6::Zero();
  bool m_haveReference = false;
  double m_motion = 0.0; ///< the bound on |dX| of the motion commanded since the reference
  double m_lastJump = 0.0, m_lastBound = 0.0;
  Vector6 m_lastRefused = Vector6::Zero();
  int m_refused = 0; ///< refused estimates in a row, each agreeing with the one before

  /** The estimation noise allowed about an estimate \p X: the margin and a share of |X|. */
  double noise(const Vector6 &X) const;
  bool anchor(const Vector6 &X);
};

} // namespace vmserv
