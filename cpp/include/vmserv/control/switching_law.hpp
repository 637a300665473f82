#pragma once
/** \file switching_law.hpp
 *  \brief Comparison method (b) of Section IV: IBVS to the next image of the path, switched to the
 *  following one as soon as N_h of its points are visible (or once the target is reached).
 */
#include "vmserv/control/image_based_servo.hpp"
#include "vmserv/control/method_law.hpp"

namespace vmserv {

/** \brief The switching law; one step() a frame. */
class SwitchingLaw final : public MethodLaw {
public:
  SwitchingLaw(const ImagePathData &path, const ControllerParams &params);
  /** \brief The step on the perception in \p ctx; res carries the step's figures so far. */
  StepResult step(LawContext &ctx, StepResult res) override;
  /** \brief The image servoed on. */
  int target() const { return m_target; }

private:
  ImageBasedServo m_servo;
  int m_target = 1;
  TargetHold m_hold;
};

} // namespace vmserv
