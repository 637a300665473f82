#include "vmserv/control/switching_law.hpp"

#include "vmserv/control/step_outcome.hpp"

#include <algorithm>

namespace vmserv {

SwitchingLaw::SwitchingLaw(const ImagePathData &path, const ControllerParams &params)
    : m_servo(path.camera(), params.finalGain, params.planeDistance, params.dt) {}

StepResult SwitchingLaw::step(LawContext &ctx, StepResult res) {
  const ImagePathData &path = ctx.path;
  const ControllerParams &p = ctx.params;
  const int N = path.last();
  // switch as soon as the next image can be servoed on: N_h of its points visible, or all of the
  // matching set when that is smaller
  while (m_target < N && ctx.visible.perImage[m_target + 1] >=
                             std::min(p.nH, std::max(4, static_cast<int>(path.matchingSet(m_target).size()))))
    ++m_target;
  const int k = m_target;
  ServoFeatures f;
  if (!ImageBasedServo::target(k, ctx, res, f))
    return res;
  ViewToImage view;
  if (!m_servo.compute(k, f, f.inTarget, f.inTarget, ctx, res, view))
    return res;
  ControllerStatus status = ControllerStatus::Running;
  if (k == N) {
    res.errorNorm = view.partialPose.norm();
    if (ctx.convergence.converges(view.partialPose))
      return stopStep(res, ControllerStatus::Converged, "", ctx.numTracked);
    status = ControllerStatus::FinalApproach;
  } else if (m_hold.held(res.potential, p.intermediateTolerancePx)) {
    ++m_target; // reached its target before enough of the next image came into view: move on
  }
  ctx.progress.record(4 * k + 1, res.potential, p.dt, p.stallTime);
  return finishStep(res, status, p, ctx.progress.stalled, ctx.numTracked);
}

} // namespace vmserv
