#pragma once
/** \file unicycle_final_law.hpp
 *  \brief The final stage for a unicycle base (qdot = (v, omega) at its axle's centre): from the
 *  visual error X = [t/d, theta u] to the desired image, the goal's position and heading in the
 *  base frame; drive to the goal's position (forward or backward, whichever faces it), then turn
 *  in place to the goal's heading. A 6-DOF final servo cannot be followed by such a base: its
 *  sideways component would be lost and the lateral error never corrected.
 */
#include "vmserv/control/robot_jacobian.hpp"
#include "vmserv/types.hpp"

namespace vmserv {

/** \brief The parameters of the unicycle's final law. */
struct UnicycleFinalParams {
  double gain = 1.0;           ///< lambda [1/s]: v = lambda rho cos(alpha), omega = 2 lambda alpha
  double planeDistance = 0.8;  ///< d [m]: t = d (t/d)
  double reachedRadius = 5e-4; ///< the position is reached under this distance [m]...
  double leaveRadius = 1e-3;   ///< ...and driven to again beyond this one [m]
};

/** \brief The goal of the base in its current frame e. */
struct BaseGoal {
  double x = 0.0, y = 0.0; ///< the goal's axle centre in e [m]
  double heading = 0.0;    ///< the goal's heading about z_e [rad]
};

/** \brief The law, with its reached/driving state. */
class UnicycleFinalLaw {
public:
  explicit UnicycleFinalLaw(const UnicycleFinalParams &params = {})
      : m_params(params) {}

  /** \brief The goal in the base frame from X (current camera to desired camera) and cMe. */
  BaseGoal goal(const Vector6 &X, const Eigen::Matrix4d &cMe) const;
  /** \brief qdot = (v, omega) toward the goal (unsaturated). */
  Eigen::VectorXd velocity(const Vector6 &X, const RobotJacobian &robot);
  /** \brief qdot = (v, omega) that follows a view along a path: the heading error first, the
   *  distance along the base's axis by v, the lateral error while moving (Samson's tracking form:
   *  v = lambda x, omega = lambda heading + lambda v y / d^2). Stateless; for a forward-looking
   *  camera, whose view must stay on the scene ahead. */
  Eigen::VectorXd followVelocity(const Vector6 &X, const RobotJacobian &robot) const;
  /** \brief Whether the position is reached and the base turns in place. */
  bool turningInPlace() const { return m_reached; }
  /** \brief The law's stage, for the stall test (a later stage is progress): 2 k while the base
   *  drives to the goal's position, 2 k + 1 while it turns in place, where k counts the times the
   *  position was left again after it was reached (an estimate moved by an occluder crossing the
   *  goal view, a push), up to kFreshVisits. Each new visit is judged on its own metric, not on
   *  the best of an earlier one; after kFreshVisits the visits share their best. */
  int stage() const { return 2 * m_visits + (m_reached ? 1 : 0); }
  static constexpr int kFreshVisits = 3;

private:
  UnicycleFinalParams m_params;
  bool m_reached = false;
  int m_visits = 0;
};

} // namespace vmserv
