#include "vmserv/control/proposed_law.hpp"

#include "vmserv/control/matching_set_selection.hpp"
#include "vmserv/control/step_outcome.hpp"

#include <algorithm>

namespace vmserv {

ProposedLaw::ProposedLaw(const ImagePathData &path, const ControllerParams &params,
                         const VisibilityPotential &freeArea, MatchingSetSelection &selection,
                         const RobotJacobian *robot)
    : m_path(path)
    , m_params(params)
    , m_selection(selection)
    , m_potential(freeArea, path.camera(),
                  {params.mode, params.eps, params.planeDistance, params.holdGain, params.potentialYaw}) {
  setRobot(robot);
}

void ProposedLaw::setRobot(const RobotJacobian *robot) {
  m_drive = makePotentialDrive(m_potential, m_path, robot);
  m_final = makeFinalLaw(m_path, m_params, robot);
}

StepResult ProposedLaw::step(LawContext &ctx, StepResult res) {
  if (inFinalStage(ctx))
    return finalApproach(ctx, res); // 7. the final law on the view to the desired image
  return potentialStage(ctx, res);  // 5-6. attracted set, visibility-potential law
}

bool ProposedLaw::inFinalStage(LawContext &ctx) {
  const int N = m_path.last();
  const int need =
      std::min(m_params.finalMinPoints, std::max(4, static_cast<int>(m_path.matchingSet(N - 1).size())));
  if (!m_finalStage && ctx.visible.perImage[N] >= need) {
    m_finalStage = true;
    ctx.focus.atDesired = true;
  }
  return m_finalStage;
}

StepResult ProposedLaw::finalApproach(LawContext &ctx, StepResult res) {
  const int N = m_path.last();
  std::string why;
  const std::optional<ViewToImage> view = ctx.geometry.viewTo(N, why);
  if (!view)
    return stopStep(res, ControllerStatus::GeometryFailed, "final stage: " + why, ctx.numTracked);
  const Vector6 &X = view->partialPose;
  res.errorNorm = X.norm();
  res.attracted = N;
  ctx.focus = {N, N - 1, true};
  if (ctx.convergence.converges(X))
    return stopStep(res, ControllerStatus::Converged, "", ctx.numTracked);
  FinalProgress progress;
  if (!m_final->command(*view, ctx, res, progress))
    return res;
  ctx.progress.record(2 * N + 1 + progress.stage, progress.metric, m_params.dt, m_params.stallTime);
  res.conditionNumber = 1.0;
  return finishStep(res, ControllerStatus::FinalApproach, m_params, ctx.progress.stalled, ctx.numTracked);
}

StepResult ProposedLaw::potentialStage(LawContext &ctx, StepResult res) {
  const int a = m_selection.attracted(res.iStar);
  ctx.focus = {a + 1, std::max(0, res.iStar), false};
  if (!m_potential.compute(a, ctx, res, *m_drive))
    return res;
  if (m_params.mode == ControlMode::Default)
    m_selection.recordPotential(a, res.potential, res.numAttractedVisible == res.numAttracted);
  ctx.progress.record(2 * a, res.potential, m_params.dt, m_params.stallTime);
  return finishStep(res, ControllerStatus::Running, m_params, ctx.progress.stalled, ctx.numTracked);
}

} // namespace vmserv
