#include "vmserv/geometry/pose.hpp"

#include <cmath>
#include <sstream>

namespace vmserv {

namespace {
// Why R is not a rotation, or empty if it is one.
std::string rotationFault(const Eigen::Matrix3d &R) {
  const double dev = (R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
  if (!(dev <= kRigidTolerance)) {
    std::ostringstream os;
    os << "not orthonormal (max |R^T R - I| = " << dev << ", tolerance " << kRigidTolerance << ")";
    return os.str();
  }
  if (!(R.determinant() > 0.0))
    return "a reflection (determinant -1)";
  return "";
}
} // namespace

void requireRotation(const Eigen::Matrix3d &R, const std::string &name) {
  requireFinite(R, name);
  const std::string fault = rotationFault(R);
  if (!fault.empty())
    throw InvalidInput(name + ": not a rotation matrix: " + fault);
}

void requireRigid(const Pose &aMb, const std::string &name) {
  requireFinite(aMb, name);
  const Eigen::RowVector4d last = aMb.row(3);
  if (last != Eigen::RowVector4d(0.0, 0.0, 0.0, 1.0)) {
    std::ostringstream os;
    os << name << ": not a rigid transform: its last row is [" << last << "], expected [0 0 0 1]";
    throw InvalidInput(os.str());
  }
  const std::string fault = rotationFault(aMb.topLeftCorner<3, 3>());
  if (!fault.empty())
    throw InvalidInput(name + ": not a rigid transform: its rotation block is " + fault);
}

Pose orthonormalized(const Pose &aMb) {
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(aMb.topLeftCorner<3, 3>(),
                                              Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d R = svd.matrixU() * svd.matrixV().transpose();
  if (R.determinant() < 0.0) {
    Eigen::Matrix3d U = svd.matrixU();
    U.col(2) = -U.col(2);
    R = U * svd.matrixV().transpose();
  }
  Pose out = aMb;
  out.topLeftCorner<3, 3>() = R;
  out.row(3) << 0.0, 0.0, 0.0, 1.0;
  return out;
}

vpHomogeneousMatrix toVisp(const Pose &aMb, const std::string &name) {
  requireRigid(aMb, name);
  const Pose M = orthonormalized(aMb);
  vpHomogeneousMatrix out;
  for (unsigned int i = 0; i < 4; ++i)
    for (unsigned int j = 0; j < 4; ++j)
      out[i][j] = M(i, j);
  return out;
}

Pose fromVisp(const vpHomogeneousMatrix &aMb) {
  Pose out;
  for (unsigned int i = 0; i < 4; ++i)
    for (unsigned int j = 0; j < 4; ++j)
      out(i, j) = aMb[i][j];
  return out;
}

} // namespace vmserv
