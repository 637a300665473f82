#include "vmserv/control/image_based_servo.hpp"

#include "vmserv/control/interaction.hpp"
#include "vmserv/control/step_outcome.hpp"

#include <sstream>

namespace vmserv {

ServoFeatures ImageBasedServo::features(int k, const ImagePathData &path, const VisibleSet &visible) {
  const PathImage &im = path.image(k);
  ServoFeatures f;
  std::vector<int> rows;
  std::vector<cv::Point2f> cur;
  for (std::size_t r = 0; r < im.ids.size(); ++r) {
    cv::Point2f at;
    if (visible.find(im.ids[r], at)) {
      rows.push_back(static_cast<int>(r));
      cur.push_back(at);
      f.ids.push_back(im.ids[r]);
    }
  }
  const Eigen::Index n = static_cast<Eigen::Index>(rows.size());
  f.current.resize(n, 2);
  f.inTarget.resize(n, 2);
  for (Eigen::Index j = 0; j < n; ++j) {
    f.current(j, 0) = cur[j].x;
    f.current(j, 1) = cur[j].y;
    f.inTarget.row(j) = im.pixels.row(rows[j]);
  }
  return f;
}

bool ImageBasedServo::target(int k, LawContext &ctx, StepResult &res, ServoFeatures &f) {
  const ImagePathData &path = ctx.path;
  res.attracted = k;
  ctx.focus = {k, k - 1, k == path.last()};
  f = features(k, path, ctx.visible);
  const int n = static_cast<int>(f.ids.size());
  res.numAttracted = static_cast<int>(path.image(k).ids.size());
  res.numAttractedVisible = n;
  if (n >= 4)
    return true;
  std::ostringstream os;
  os << "only " << n << " points of target image " << k << " are visible: stopped";
  res = stopStep(res, ControllerStatus::FeaturesLost, os.str(), ctx.numTracked);
  return false;
}

bool ImageBasedServo::compute(int k, const ServoFeatures &f, const Points2 &desired,
                              const Points2 &desiredNext, LawContext &ctx, StepResult &res,
                              ViewToImage &view) const {
  std::string why;
  const std::optional<ViewToImage> v = ctx.geometry.viewTo(k, why);
  if (!v) {
    res = stopStep(res, ControllerStatus::GeometryFailed, "ibvs: " + why, ctx.numTracked);
    return false;
  }
  view = *v;
  const Points2 ms = m_cam.toMetric(f.current), md = m_cam.toMetric(desired),
                mdNext = m_cam.toMetric(desiredNext);
  Eigen::VectorXd rho;
  try {
    rho = ctx.geometry.depthRatios(k, f.ids, ms);
  } catch (const InvalidInput &e) {
    res = stopStep(res, ControllerStatus::NonPositiveDepth, e.what(), ctx.numTracked);
    return false;
  }
  const Eigen::MatrixXd L = interactionMatrix(ms, rho, m_planeDistance);
  const Eigen::Index n = ms.rows();
  Eigen::VectorXd e(2 * n), ff(2 * n);
  for (Eigen::Index j = 0; j < n; ++j) {
    e(2 * j) = ms(j, 0) - md(j, 0);
    e(2 * j + 1) = ms(j, 1) - md(j, 1);
    ff(2 * j) = (mdNext(j, 0) - md(j, 0)) / m_dt;
    ff(2 * j + 1) = (mdNext(j, 1) - md(j, 1)) / m_dt;
  }
  double cond = 0.0;
  const Eigen::MatrixXd Lp = pseudoInverse(L, cond);
  res.twist = -m_gain * Lp * e + Lp * ff;
  res.conditionNumber = cond;
  res.potential = (f.current - desired).rowwise().norm().mean();
  return true;
}

} // namespace vmserv
