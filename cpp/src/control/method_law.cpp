#include "vmserv/control/method_law.hpp"

#include "vmserv/control/interpolation_law.hpp"
#include "vmserv/control/proposed_law.hpp"
#include "vmserv/control/switching_law.hpp"

namespace vmserv {

std::unique_ptr<MethodLaw> makeMethodLaw(const ImagePathData &path, const ControllerParams &params,
                                         const VisibilityPotential &freeArea, MatchingSetSelection &selection,
                                         const RobotJacobian *robot) {
  switch (params.method) {
  case Method::Interpolation:
    return std::make_unique<InterpolationLaw>(path, params);
  case Method::Switching:
    return std::make_unique<SwitchingLaw>(path, params);
  case Method::Proposed:
    break;
  }
  return std::make_unique<ProposedLaw>(path, params, freeArea, selection, robot);
}

} // namespace vmserv
