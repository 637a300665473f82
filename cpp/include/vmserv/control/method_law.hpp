#pragma once
/** \file method_law.hpp
 *  \brief The control law of the method (ControllerParams::method), chosen once when the
 *  controller is built (makeMethodLaw): the proposed law (ProposedLaw), comparison method (a)
 *  (InterpolationLaw) or (b) (SwitchingLaw). One step() a frame, on the frame's perception.
 */
#include "vmserv/control/law_context.hpp"

#include <memory>

namespace vmserv {

class MatchingSetSelection;

/** \brief The interface of the methods' laws. */
class MethodLaw {
public:
  virtual ~MethodLaw() = default;
  /** \brief The step on the perception in \p ctx; \p res carries the step's figures so far. */
  virtual StepResult step(LawContext &ctx, StepResult res) = 0;
  /** \brief Whether the law asks first, at the next step, the view to the image it worked toward
   *  (PerceptionFocus::focus): then that view is prepared alongside the next frame's tracking. */
  virtual bool asksFocusView() const { return false; }
  /** \brief Solve on the velocities of \p robot (null: a 6-DOF camera's twist), which must
   *  outlive the law or the next call; the laws that depend on it are chosen anew. */
  virtual void setRobot(const RobotJacobian * /*robot*/) {}
};

/** \brief The law of \p params.method on \p path; \p selection (the matching sets' selection of
 *  the controller) and \p robot (null without one) must outlive it. */
std::unique_ptr<MethodLaw> makeMethodLaw(const ImagePathData &path, const ControllerParams &params,
                                         const VisibilityPotential &freeArea, MatchingSetSelection &selection,
                                         const RobotJacobian *robot);

} // namespace vmserv
