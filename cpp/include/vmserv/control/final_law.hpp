#pragma once
/** \file final_law.hpp
 *  \brief The law of the final stage: from the view to the desired image, the step's command.
 *  Chosen once, when the controller is built or its robot is set (makeFinalLaw): the hybrid servo
 *  on X on a planar path, the 2.5D servo on a path with local 3D structure, either solved on a
 *  robot's velocities when it has a Jacobian (qdot = J^+ T), and a unicycle's own law (drive to
 *  the goal's position, then turn in place).
 */
#include "vmserv/control/law_context.hpp"
#include "vmserv/control/view_geometry.hpp"

#include <memory>

namespace vmserv {

/** \brief Where a final law is: its stage (0 toward the goal, 1 a last motion such as turning in
 *  place; a law that goes back to an earlier motion may number the later visits on) and the
 *  metric that decreases within that stage (lower is better). */
struct FinalProgress {
  int stage = 0;
  double metric = 0.0;
};

/** \brief The interface of the final stage's laws. */
class FinalLaw {
public:
  virtual ~FinalLaw() = default;
  /** \brief The command toward the desired image from the view \p view to it: res.twist
   *  (unsaturated), and with a robot res.robotVelocity (qdot within its bounds), res.saturation
   *  and res.twist = J qdot; \p progress receives the law's progress. Returns false with res
   *  stopped (zero twist, status, reason) when no command can be computed. */
  virtual bool command(const ViewToImage &view, LawContext &ctx, StepResult &res,
                       FinalProgress &progress) = 0;
};

/** \brief The final law for \p path (with structure or planar) and \p robot (null: a 6-DOF
 *  camera); \p robot must outlive the law. */
std::unique_ptr<FinalLaw> makeFinalLaw(const ImagePathData &path, const ControllerParams &params,
                                       const RobotJacobian *robot);

} // namespace vmserv
