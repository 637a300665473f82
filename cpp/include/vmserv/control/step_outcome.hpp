#pragma once
/** \file step_outcome.hpp
 *  \brief How a step ends: stopped (zero twist, a status and the reason), or finished (the law's
 *  twist saturated, then the finiteness and stall checks).
 */
#include "vmserv/control/controller.hpp"

#include <string>

namespace vmserv {

/** \brief \p res with a zero twist, \p status and the reason \p why. */
StepResult stopStep(StepResult res, ControllerStatus status, const std::string &why, int numTracked);

/** \brief \p res with its twist saturated to the speed limits and \p status; NUMERICAL_FAILURE
 *  (zero twist) if the twist is not finite, STALLED (zero twist) if \p stalled. */
StepResult finishStep(StepResult res, ControllerStatus status, const ControllerParams &params, bool stalled,
                      int numTracked);

} // namespace vmserv
