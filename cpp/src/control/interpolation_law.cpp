#include "vmserv/control/interpolation_law.hpp"

#include "vmserv/control/step_outcome.hpp"

#include <visp3/core/vpRotationMatrix.h>
#include <visp3/core/vpThetaUVector.h>

#include <algorithm>
#include <cmath>

namespace vmserv {

namespace {

// The rotation of axis-angle vector theta u (ViSP's exponential of so(3)).
Eigen::Matrix3d rotationFromThetaU(const Eigen::Vector3d &tu) {
  const vpRotationMatrix R(vpThetaUVector(tu.x(), tu.y(), tu.z()));
  Eigen::Matrix3d out;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c)
      out(r, c) = R[r][c];
  return out;
}

} // namespace

Points2 interpolatedFeatures(const PlanarMotion &m, double tau, const Points2 &pixK,
                             const CameraIntrinsics &cam) {
  const Eigen::Matrix3d Rt = rotationFromThetaU(tau * thetaU(m.R));
  const Eigen::Matrix3d H = Rt.transpose() * m.R + (1.0 - tau) * Rt.transpose() * m.tOverD * m.n.transpose();
  return transferPoints(cam.K() * H * cam.Kinv(), pixK);
}

InterpolationLaw::InterpolationLaw(const ImagePathData &path, const ControllerParams &params)
    : m_servo(path.camera(), params.finalGain, params.planeDistance, params.dt) {}

StepResult InterpolationLaw::step(LawContext &ctx, StepResult res) {
  const ImagePathData &path = ctx.path;
  const ControllerParams &p = ctx.params;
  const CameraIntrinsics &cam = path.camera();
  const int N = path.last();
  const int k = m_target;
  ServoFeatures f;
  if (!ImageBasedServo::target(k, ctx, res, f))
    return res;
  Points2 desired = f.inTarget, desiredNext = f.inTarget;
  if (!m_reachingTarget) {
    if (!m_motion) {
      // the planned displacement of the pair (k-1, k), from the path's collineation
      const Eigen::Matrix3d H = normalizeCollineation(cam.Kinv() * path.consecutive(k - 1) * cam.K());
      DecompositionPrior prior;
      prior.normal = Eigen::Vector3d(0.0, 0.0, 1.0);
      try {
        m_motion = decomposeCollineation(H, prior);
      } catch (const InvalidInput &e) {
        return stopStep(res, ControllerStatus::GeometryFailed, std::string("interpolation: ") + e.what(),
                        ctx.numTracked);
      }
      const double duration = std::max(m_motion->tOverD.norm() * p.planeDistance / (0.8 * p.maxLinearSpeed),
                                       thetaU(m_motion->R).norm() / (0.8 * p.maxAngularSpeed));
      m_steps = std::max(1, static_cast<int>(std::ceil(duration / p.dt)));
      m_start = res.step;
    }
    const double tau = std::min(1.0, static_cast<double>(res.step - m_start) / m_steps);
    const double tauNext = std::min(1.0, tau + 1.0 / m_steps);
    desired = interpolatedFeatures(*m_motion, tau, f.inTarget, cam);
    desiredNext = interpolatedFeatures(*m_motion, tauNext, f.inTarget, cam);
    if (tau >= 1.0)
      m_reachingTarget = true;
  }
  ViewToImage view;
  if (!m_servo.compute(k, f, desired, desiredNext, ctx, res, view))
    return res;
  ControllerStatus status = ControllerStatus::Running;
  if (k == N && m_reachingTarget) {
    res.errorNorm = view.partialPose.norm();
    if (ctx.convergence.converges(view.partialPose))
      return stopStep(res, ControllerStatus::Converged, "", ctx.numTracked);
    status = ControllerStatus::FinalApproach;
  } else if (m_reachingTarget && m_hold.held(res.potential, p.intermediateTolerancePx)) {
    ++m_target; // intermediate image reached: plan the next pair from here
    m_reachingTarget = false;
    m_motion.reset();
  }
  if (m_reachingTarget)
    ctx.progress.record(4 * k + 1, res.potential, p.dt, p.stallTime);
  else
    ctx.progress.advancing(); // the interpolation advances with time
  return finishStep(res, status, p, ctx.progress.stalled, ctx.numTracked);
}

} // namespace vmserv
