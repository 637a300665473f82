#include "vmserv/control/structure_final_servo.hpp"

#include <cmath>
#include <sstream>

#include <visp3/core/vpRotationMatrix.h>
#include <visp3/core/vpThetaUVector.h>
#include <visp3/visual_features/vpFeatureDepth.h>
#include <visp3/visual_features/vpFeaturePoint.h>
#include <visp3/visual_features/vpFeatureThetaU.h>
#include <visp3/vs/vpServo.h>

namespace vmserv {

Vector6 StructureFinalServo::twist(const Vector6 &X, const Eigen::Vector3d &centroid) const {
  if (!X.allFinite() || !centroid.allFinite())
    throw InvalidInput("2.5D servo: the pose or the reference point is not finite");
  const double D = m_params.planeDistance;
  // cRd from theta u(cRd) = -X_r; the reference point in the desired (Pd) and current (Pc)
  // frames, in the assumed metres: c t_d = -X_t d_N, P = centroid d_N, d_N = D
  const vpRotationMatrix cRd(vpThetaUVector(-X(3), -X(4), -X(5)));
  Eigen::Matrix3d R;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c)
      R(r, c) = cRd[r][c];
  const Eigen::Vector3d Pd = D * centroid;
  const Eigen::Vector3d Pc = R * Pd - D * X.head<3>();
  if (!(Pd.z() > 0.0) || !(Pc.z() > 0.0)) {
    std::ostringstream os;
    os << "2.5D servo: the reference point is behind the " << (Pd.z() > 0.0 ? "current" : "desired")
       << " camera";
    throw InvalidInput(os.str());
  }
  vpFeaturePoint p, pd;
  p.buildFrom(Pc.x() / Pc.z(), Pc.y() / Pc.z(), Pc.z());
  pd.buildFrom(Pd.x() / Pd.z(), Pd.y() / Pd.z(), Pd.z());
  vpFeatureDepth logZ;
  logZ.buildFrom(p.get_x(), p.get_y(), Pc.z(), std::log(Pc.z() / Pd.z())); // desired: 0
  vpFeatureThetaU tu(vpFeatureThetaU::cdRc);
  vpRotationMatrix cdRc = cRd.inverse();
  tu.buildFrom(cdRc); // desired: 0
  vpServo task;
  task.setServo(vpServo::EYEINHAND_CAMERA);
  task.setInteractionMatrixType(vpServo::CURRENT, vpServo::PSEUDO_INVERSE);
  task.setLambda(m_params.gain);
  task.addFeature(p, pd);
  task.addFeature(logZ);
  task.addFeature(tu);
  const vpColVector v = task.computeControlLaw();
  Vector6 T;
  for (int k = 0; k < 6; ++k)
    T(k) = v[k];
  return T;
}

} // namespace vmserv
