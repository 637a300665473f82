#include "vmserv/types.hpp"

#include <cmath>
#include <sstream>

namespace vmserv {

void CameraIntrinsics::validate() const {
  if (!(std::isfinite(px) && std::isfinite(py) && std::isfinite(u0) && std::isfinite(v0)))
    throw InvalidInput("camera intrinsics: px, py, u0, v0 must be finite");
  if (!(px > 0.0 && py > 0.0))
    throw InvalidInput("camera intrinsics: focal lengths px and py must be positive");
  if (!(px >= kMinFocalPx && py >= kMinFocalPx && px <= kMaxFocalPx && py <= kMaxFocalPx)) {
    std::ostringstream os;
    os << "camera intrinsics: focal lengths px and py must lie in [" << kMinFocalPx << ", " << kMaxFocalPx
       << "] px, got " << px << " and " << py;
    throw InvalidInput(os.str());
  }
  if (!(std::abs(u0) <= kMaxPrincipalPointPx && std::abs(v0) <= kMaxPrincipalPointPx)) {
    std::ostringstream os;
    os << "camera intrinsics: the principal point (u0, v0) must lie within " << kMaxPrincipalPointPx
       << " px of the origin, got (" << u0 << ", " << v0 << ")";
    throw InvalidInput(os.str());
  }
  if (width <= 0 || height <= 0)
    throw InvalidInput("camera intrinsics: width and height must be positive");
  if (static_cast<double>(width) * static_cast<double>(height) > kMaxImagePixels) {
    std::ostringstream os;
    os << "camera intrinsics: a " << width << "x" << height << " image exceeds " << kMaxImagePixels / 1e6
       << " megapixels";
    throw InvalidInput(os.str());
  }
}

Eigen::Matrix3d CameraIntrinsics::K() const {
  Eigen::Matrix3d k;
  k << px, 0.0, u0, 0.0, py, v0, 0.0, 0.0, 1.0;
  return k;
}

Eigen::Matrix3d CameraIntrinsics::Kinv() const {
  Eigen::Matrix3d k;
  k << 1.0 / px, 0.0, -u0 / px, 0.0, 1.0 / py, -v0 / py, 0.0, 0.0, 1.0;
  return k;
}

Points2 CameraIntrinsics::toMetric(const Points2 &pixels) const {
  Points2 out(pixels.rows(), 2);
  out.col(0) = (pixels.col(0).array() - u0) / px;
  out.col(1) = (pixels.col(1).array() - v0) / py;
  return out;
}

Points2 CameraIntrinsics::toPixels(const Points2 &metric) const {
  Points2 out(metric.rows(), 2);
  out.col(0) = metric.col(0).array() * px + u0;
  out.col(1) = metric.col(1).array() * py + v0;
  return out;
}

void requireFinite(const Eigen::Ref<const Eigen::MatrixXd> &m, const std::string &name) {
  for (Eigen::Index r = 0; r < m.rows(); ++r)
    for (Eigen::Index c = 0; c < m.cols(); ++c)
      if (!std::isfinite(m(r, c))) {
        std::ostringstream os;
        os << name << ": non-finite value (NaN or Inf) at row " << r << ", column " << c;
        throw InvalidInput(os.str());
      }
}

} // namespace vmserv
