#include "vmserv/control/proposed_law.hpp"

#include "vmserv/control/matching_set_selection.hpp"
#include "vmserv/control/step_outcome.hpp"

#include <algorithm>
#include <sstream>

namespace vmserv {

ProposedLaw::ProposedLaw(const ImagePathData &path, const ControllerParams &params,
                         const VisibilityPotential &freeArea, MatchingSetSelection &selection,
                         const RobotJacobian *robot)
    : m_path(path)
    , m_params(params)
    , m_selection(selection)
    , m_potential(freeArea, path.camera(),
                  {params.mode, params.eps, params.planeDistance, params.holdGain, params.potentialYaw})
    , m_gate({params.mode == ControlMode::Default ? params.finalMaxJump : 0.0, params.planeDistance}) {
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
  if (!m_gate.accept(X)) { // the view changed, not the camera: still, no progress meanwhile
    if (m_accepted)        // and the geometry of the last accepted X, for the next frame
      ctx.geometry.restore(*m_accepted);
    ctx.progress.record(2 * N + 1 + m_lastProgress.stage, m_lastProgress.metric, m_params.dt,
                        m_params.stallTime);
    std::ostringstream os;
    os << "final stage: holding still, the estimate of X moved by " << m_gate.lastJump()
       << " where the motion commanded allows " << m_gate.lastBound() << " (the view is occluded?)";
    return stopStep(res, ControllerStatus::FinalApproach, os.str(), ctx.numTracked);
  }
  m_accepted = ctx.geometry.save();
  if (ctx.convergence.converges(X))
    return stopStep(res, ControllerStatus::Converged, "", ctx.numTracked);
  FinalProgress progress;
  if (!m_final->command(*view, ctx, res, progress))
    return res;
  m_lastProgress = progress;
  ctx.progress.record(2 * N + 1 + progress.stage, progress.metric, m_params.dt, m_params.stallTime);
  res.conditionNumber = 1.0;
  StepResult out =
      finishStep(res, ControllerStatus::FinalApproach, m_params, ctx.progress.stalled, ctx.numTracked);
  m_gate.commanded(out.twist, m_params.dt);
  return out;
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
