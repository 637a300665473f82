#pragma once
/** \file potential_drive.hpp
 *  \brief What the visibility-potential law's descent commands, chosen once, when the controller
 *  is built or its robot is set (makePotentialDrive): a 6-DOF camera's twist (in the law's
 *  mode), a robot's k velocities qdot = -eps (L J)^+ grad V, or, for a unicycle on a path with
 *  structure (a forward-looking camera), the follow law on the reference image's view: there the
 *  potential's gradient on (v, omega) would back the base up or turn it away, and following each
 *  next image's view brings that image's points into view as it goes.
 */
#include "vmserv/control/visibility_potential_law.hpp"

#include <memory>

namespace vmserv {

/** \brief The interface of the drives. */
class PotentialDrive {
public:
  virtual ~PotentialDrive() = default;
  /** \brief Fills res.twist (unsaturated) and res.conditionNumber, and with a robot
   *  res.robotVelocity (qdot within its bounds), res.saturation and res.twist = J qdot, from the
   *  interaction matrix \p L (2n x 6) of the attracted points, the potential's \p gradient and
   *  the \p view to the reference image. */
  virtual void drive(const Eigen::MatrixXd &L, const Eigen::VectorXd &gradient, const ViewToImage &view,
                     StepResult &res) const = 0;
};

/** \brief The drive of \p law for \p path (with structure or planar) and \p robot (null: a 6-DOF
 *  camera); \p law and \p robot must outlive it. */
std::unique_ptr<PotentialDrive> makePotentialDrive(const VisibilityPotentialLaw &law,
                                                   const ImagePathData &path, const RobotJacobian *robot);

} // namespace vmserv
