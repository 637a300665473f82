// The comparison methods of Section IV on the controller's perception: image-based visual servoing
// (IBVS) to the images of the path, (a) along interpolated feature trajectories, converging to every
// image, or (b) switched to the next image as soon as N_h of its points are visible.
#include "vmserv/control/controller.hpp"

#include "controller_impl.hpp"
#include "vmserv/control/interaction.hpp"

#include <cmath>
#include <sstream>

namespace vmserv {

namespace {

Eigen::Matrix3d rotationFromThetaU(const Eigen::Vector3d &tu) {
  const double theta = tu.norm();
  if (theta < 1e-12)
    return Eigen::Matrix3d::Identity();
  return Eigen::AngleAxisd(theta, tu / theta).toRotationMatrix();
}

// Pixel positions of the points m (pixels of psi_k) seen from the pose at fraction tau of the
// displacement (k-1)M_k = (R, t) (rotation along the geodesic, translation linearly):
// tauH_k = R_tau^T R + (1 - tau) R_tau^T (t/d) n^T.
Points2 interpolatedFeatures(const PlanarMotion &m, double tau, const Points2 &pixK,
                             const CameraIntrinsics &cam) {
  const Eigen::Matrix3d Rt = rotationFromThetaU(tau * thetaU(m.R));
  const Eigen::Matrix3d H = Rt.transpose() * m.R + (1.0 - tau) * Rt.transpose() * m.tOverD * m.n.transpose();
  return transferPoints(cam.K() * H * cam.Kinv(), pixK);
}

} // namespace

StepResult Controller::baselineStep(StepResult res) {
  Impl &S = *m_impl;
  const CameraIntrinsics &cam = m_path.camera();
  const int N = m_path.last();
  const int tracked = static_cast<int>(S.ids.size());
  const bool interpolation = m_params.method == Method::Interpolation;
  if (!interpolation)      // (b): switch as soon as the next image can be servoed on: N_h of its points
    while (S.target < N && // visible, or all of the matching set when that is smaller
           res.visiblePerImage[S.target + 1] >=
               std::min(m_params.nH, std::max(4, static_cast<int>(m_path.matchingSet(S.target).size()))))
      ++S.target;
  const int k = S.target;
  res.attracted = k;
  S.focus = k;
  S.behind = k - 1;
  // servoing on the desired image: its points are re-measured against it (same perception as
  // the proposed law's final stage)
  S.finalStage = (k == N);

  // the features: tracked points of psi_k, current and desired
  const PathImage &im = m_path.image(k);
  std::vector<int> rows;
  std::vector<cv::Point2f> cur;
  for (std::size_t r = 0; r < im.ids.size(); ++r) {
    const auto it = S.visible.find(im.ids[r]);
    if (it != S.visible.end()) {
      rows.push_back(static_cast<int>(r));
      cur.push_back(it->second);
    }
  }
  const int n = static_cast<int>(rows.size());
  res.numAttracted = static_cast<int>(im.ids.size());
  res.numAttractedVisible = n;
  if (n < 4) {
    std::ostringstream os;
    os << "only " << n << " points of target image " << k << " are visible: stopped";
    return detail::stopped(res, ControllerStatus::FeaturesLost, os.str(), tracked);
  }
  Points2 s(n, 2), mk(n, 2);
  for (int j = 0; j < n; ++j) {
    s(j, 0) = cur[j].x;
    s(j, 1) = cur[j].y;
    mk.row(j) = im.pixels.row(rows[j]);
  }
  Points2 sd = mk, sdNext = mk; // desired features now and one period later
  double tau = 1.0;
  if (interpolation && !S.reachingTarget) {
    if (!S.interpMotion) {
      // the planned displacement of the pair (k-1, k), from the path's collineation
      const Eigen::Matrix3d H = normalizeCollineation(cam.Kinv() * m_path.consecutive(k - 1) * cam.K());
      DecompositionPrior prior;
      prior.normal = Eigen::Vector3d(0.0, 0.0, 1.0);
      try {
        S.interpMotion = decomposeCollineation(H, prior);
      } catch (const InvalidInput &e) {
        return detail::stopped(res, ControllerStatus::CollineationFailed,
                               std::string("interpolation: ") + e.what(), tracked);
      }
      const double duration =
          std::max(S.interpMotion->tOverD.norm() * m_params.planeDistance / (0.8 * m_params.maxLinearSpeed),
                   thetaU(S.interpMotion->R).norm() / (0.8 * m_params.maxAngularSpeed));
      S.interpSteps = std::max(1, static_cast<int>(std::ceil(duration / m_params.dt)));
      S.interpStart = res.step;
    }
    tau = std::min(1.0, static_cast<double>(res.step - S.interpStart) / S.interpSteps);
    const double tauNext = std::min(1.0, tau + 1.0 / S.interpSteps);
    sd = interpolatedFeatures(*S.interpMotion, tau, mk, cam);
    sdNext = interpolatedFeatures(*S.interpMotion, tauNext, mk, cam);
    if (tau >= 1.0)
      S.reachingTarget = true;
  }

  std::string why;
  const std::optional<PlanarMotion> m = S.decompose(k, *S.tG[k], cam, why);
  if (!m)
    return detail::stopped(res, ControllerStatus::CollineationFailed, "ibvs: " + why, tracked);
  const Points2 ms = cam.toMetric(s), md = cam.toMetric(sd), mdNext = cam.toMetric(sdNext);
  Eigen::VectorXd rho;
  try {
    rho = depthRatios(*m, ms);
  } catch (const InvalidInput &e) {
    return detail::stopped(res, ControllerStatus::NonPositiveDepth, e.what(), tracked);
  }
  const Eigen::MatrixXd L = interactionMatrix(ms, rho, m_params.planeDistance);
  Eigen::VectorXd e(2 * n), ff(2 * n);
  for (int j = 0; j < n; ++j) {
    e(2 * j) = ms(j, 0) - md(j, 0);
    e(2 * j + 1) = ms(j, 1) - md(j, 1);
    ff(2 * j) = (mdNext(j, 0) - md(j, 0)) / m_params.dt;
    ff(2 * j + 1) = (mdNext(j, 1) - md(j, 1)) / m_params.dt;
  }
  double cond = 0.0;
  const Eigen::MatrixXd Lp = detail::pseudoInverse(L, cond);
  // the same gain as the final stage: both are exponential decrease rates [1/s]
  res.twist = -m_params.finalGain * Lp * e + Lp * ff;
  res.conditionNumber = cond;
  const double meanPx = (s - sd).rowwise().norm().mean();
  res.potential = meanPx;

  ControllerStatus status = ControllerStatus::Running;
  const bool atTarget = !interpolation || S.reachingTarget;
  if (k == N && atTarget) {
    const Vector6 X = partialPose(*m);
    res.errorNorm = X.norm();
    if (S.convergence(X, m_params))
      return detail::stopped(res, ControllerStatus::Converged, "", tracked);
    status = ControllerStatus::FinalApproach;
  } else if (!interpolation) {
    // (b) reached its target before enough of the next image came into view: move on from there
    S.targetHeld = meanPx < m_params.intermediateTolerancePx ? S.targetHeld + 1 : 0;
    if (S.targetHeld >= 5) {
      ++S.target;
      S.targetHeld = 0;
    }
  } else if (S.reachingTarget) {
    S.targetHeld = meanPx < m_params.intermediateTolerancePx ? S.targetHeld + 1 : 0;
    if (S.targetHeld >= 5) { // intermediate image reached: plan the next pair from here
      ++S.target;
      S.reachingTarget = false;
      S.interpMotion.reset();
      S.targetHeld = 0;
    }
  }
  if (interpolation && !S.reachingTarget)
    S.sinceProgress = 0; // the interpolation advances with time
  else
    S.progress(4 * k + (atTarget ? 1 : 0), meanPx, m_params.stallSteps);
  return detail::finished(res, status, m_params, S.stalled, tracked);
}

} // namespace vmserv
