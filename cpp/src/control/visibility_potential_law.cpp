#include "vmserv/control/visibility_potential_law.hpp"

#include "vmserv/control/interaction.hpp"
#include "vmserv/control/potential_drive.hpp"
#include "vmserv/control/step_outcome.hpp"

namespace vmserv {

AttractedFeatures VisibilityPotentialLaw::features(const std::vector<long> &Ma, int reference,
                                                   const ImagePathData &path, const VisibleSet &visible,
                                                   const ViewGeometry &geometry) const {
  AttractedFeatures f;
  f.pixels.resize(static_cast<Eigen::Index>(Ma.size()), 2);
  f.ids.reserve(Ma.size());
  Eigen::Index n = 0;
  for (long id : Ma) {
    cv::Point2f at;
    if (visible.find(id, at)) {
      f.pixels(n, 0) = at.x;
      f.pixels(n, 1) = at.y;
      ++f.numVisible;
    } else {
      Eigen::Vector2d p;
      if (!geometry.predict(reference, path.rowOf(reference, id), p))
        continue;
      f.pixels(n, 0) = p.x();
      f.pixels(n, 1) = p.y();
    }
    f.ids.push_back(id);
    ++n;
  }
  f.pixels.conservativeResize(n, 2);
  return f;
}

double VisibilityPotentialLaw::potential(const Points2 &pixels, Eigen::VectorXd &gradient) const {
  Points2 grad;
  const double V = m_free.evaluate(pixels, &grad);
  gradient.resize(2 * pixels.rows());
  for (Eigen::Index j = 0; j < pixels.rows(); ++j) {
    gradient(2 * j) = m_cam.px * grad(j, 0);
    gradient(2 * j + 1) = m_cam.py * grad(j, 1);
  }
  return V;
}

Vector6 VisibilityPotentialLaw::twist(const Eigen::MatrixXd &L, const Eigen::VectorXd &gradient,
                                      const ViewToImage &view, double &cond) const {
  Vector6 T;
  if (m_params.mode == ControlMode::Paper) {
    T = -m_params.eps * pseudoInverse(L, cond) * gradient;
    return T;
  }
  // Addition 1 (docs/method.md): only (vx, vy) (and wz with potentialYaw) follow the potential;
  // with the full 6-DOF pseudo-inverse, rotations about x and y are the cheapest answer for far
  // points and the camera tilts and dives.
  const bool yaw = m_params.potentialYaw;
  Eigen::MatrixXd Ls(L.rows(), yaw ? 3 : 2);
  Ls.col(0) = L.col(0);
  Ls.col(1) = L.col(1);
  if (yaw)
    Ls.col(2) = L.col(5);
  const Eigen::VectorXd tsub = -m_params.eps * pseudoInverse(Ls, cond) * gradient;
  // Addition 2: (vz, wx, wy) keep the camera facing the plane at the reference view's altitude:
  // n_t -> e_z and d_t / d_r -> 1.
  const Eigen::Vector3d &nt = view.planeNormal;
  const double k = m_params.holdGain;
  T << tsub(0), tsub(1), k * m_params.planeDistance * (view.distanceRatio - 1.0), -k * nt.y(), k * nt.x(),
      yaw ? tsub(2) : 0.0;
  return T;
}

bool VisibilityPotentialLaw::compute(int a, LawContext &ctx, StepResult &res,
                                     const PotentialDrive &drive) const {
  auto stop = [&](ControllerStatus status, const std::string &why) {
    res = stopStep(res, status, why, ctx.numTracked);
    return false;
  };
  const int r = a + 1; // the reference image: M_a's points belong to I_{a+1}
  const std::vector<long> &Ma = ctx.path.matchingSet(a);
  res.attracted = a;
  res.numAttracted = static_cast<int>(Ma.size());
  if (Ma.empty())
    return stop(ControllerStatus::FeaturesLost, "the attracted matching set is empty");
  const AttractedFeatures f = features(Ma, r, ctx.path, ctx.visible, ctx.geometry);
  res.numAttractedVisible = f.numVisible;
  if (f.ids.empty())
    return stop(ControllerStatus::NonPositiveDepth,
                "every point of the attracted set maps behind the camera");
  Eigen::VectorXd gradient;
  res.potential = potential(f.pixels, gradient);
  std::string why;
  const std::optional<ViewToImage> view = ctx.geometry.viewTo(r, why);
  if (!view)
    return stop(ControllerStatus::GeometryFailed, "potential stage: " + why);
  const Points2 metric = m_cam.toMetric(f.pixels);
  Eigen::VectorXd rho;
  try {
    rho = ctx.geometry.depthRatios(r, f.ids, metric);
  } catch (const InvalidInput &e) {
    return stop(ControllerStatus::NonPositiveDepth, e.what());
  }
  const Eigen::MatrixXd L = interactionMatrix(metric, rho, m_params.planeDistance);
  drive.drive(L, gradient, *view, res);
  return true;
}

} // namespace vmserv
