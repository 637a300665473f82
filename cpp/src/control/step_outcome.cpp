#include "vmserv/control/step_outcome.hpp"

#include <cmath>
#include <sstream>

namespace vmserv {

StepResult stopStep(StepResult res, ControllerStatus status, const std::string &why, int numTracked) {
  res.status = status;
  res.message = why;
  res.twist.setZero();
  if (res.robotVelocity.size())
    res.robotVelocity.setZero();
  res.numTracked = numTracked;
  return res;
}

StepResult finishStep(StepResult res, ControllerStatus status, const ControllerParams &params, bool stalled,
                      int numTracked) {
  const double scale = saturateTwist(res.twist, params.maxLinearSpeed, params.maxAngularSpeed);
  if (res.robotVelocity.size()) // twist = J qdot: the same scale keeps both consistent
    res.robotVelocity *= scale;
  res.saturation *= scale;
  if (res.saturation == 0.0)
    return stopStep(res, ControllerStatus::NumericalFailure, "the law gave a non-finite twist: stopped",
                    numTracked);
  if (stalled) {
    std::ostringstream os;
    os << "no progress for " << params.stallTime << " s (" << std::lround(params.stallTime / params.dt)
       << " steps of " << params.dt << " s): stopped";
    return stopStep(res, ControllerStatus::Stalled, os.str(), numTracked);
  }
  res.status = status;
  return res;
}

} // namespace vmserv
