// The 2.5D final servo in closed loop with exact kinematics (ViSP's exponential map): it reaches
// the desired pose, the reference point moves straight to its place in the image, the rotation
// keeps its axis; a wrong assumed distance changes the speed, not the convergence.
#include "vmserv/control/structure_final_servo.hpp"

#include <gtest/gtest.h>

#include <visp3/core/vpExponentialMap.h>
#include <visp3/core/vpHomogeneousMatrix.h>
#include <visp3/core/vpThetaUVector.h>

#include <cmath>

using namespace vmserv;

namespace {

struct LoopRun {
  double finalTranslation = 0.0, finalRotationDeg = 0.0;
  double worstLineGap = 0.0; // largest distance of the reference point's image path to its segment
  double worstAxisGap = 0.0; // largest angle between the rotation axis and the initial one [rad]
  int steps = 0;
};

// X and the centroid over d_N, as the structure geometry gives them, from the true poses: the
// desired camera wMd, the current wMc, the reference point Pw, the desired view's distance dN.
void observe(const vpHomogeneousMatrix &wMc, const vpHomogeneousMatrix &wMd, const vpColVector &Pw, double dN,
             Vector6 &X, Eigen::Vector3d &centroid) {
  const vpHomogeneousMatrix cMd = wMc.inverse() * wMd;
  const vpThetaUVector tu(cMd.getRotationMatrix());
  for (int k = 0; k < 3; ++k) {
    X(k) = -cMd[k][3] / dN;
    X(3 + k) = -tu[k];
  }
  const vpColVector Pd = wMd.inverse() * Pw;
  centroid = Eigen::Vector3d(Pd[0], Pd[1], Pd[2]) / dN;
}

LoopRun closedLoop(const vpHomogeneousMatrix &start, const vpHomogeneousMatrix &wMd, double assumedDistance,
                   int maxSteps) {
  const double dN = 1.0; // the desired camera's true distance to its scene
  vpColVector Pw(4);
  {
    const vpColVector Pd(std::vector<double>{0.1, -0.05, 1.0, 1.0}); // 1 m in front of the goal
    Pw = wMd * Pd;
  }
  StructureFinalServo servo({1.0, assumedDistance});
  vpHomogeneousMatrix wMc = start;
  LoopRun run;
  const vpColVector P0 = wMc.inverse() * Pw;
  const vpColVector Pd = wMd.inverse() * Pw;
  const Eigen::Vector2d a(P0[0] / P0[2], P0[1] / P0[2]), b(Pd[0] / Pd[2], Pd[1] / Pd[2]);
  const vpThetaUVector tu0((wMc.inverse() * wMd).getRotationMatrix());
  const Eigen::Vector3d axis0 = Eigen::Vector3d(tu0[0], tu0[1], tu0[2]).normalized();
  const double dt = 0.04;
  for (run.steps = 0; run.steps < maxSteps; ++run.steps) {
    Vector6 X;
    Eigen::Vector3d c;
    observe(wMc, wMd, Pw, dN, X, c);
    const Vector6 T = servo.twist(X, c);
    EXPECT_TRUE(T.allFinite());
    vpColVector v(6);
    for (int k = 0; k < 6; ++k)
      v[k] = T(k);
    wMc = wMc * vpExponentialMap::direct(v, dt);
    const vpColVector P = wMc.inverse() * Pw;
    const Eigen::Vector2d x(P[0] / P[2], P[1] / P[2]);
    const Eigen::Vector2d ab = b - a;
    const double along = std::clamp((x - a).dot(ab) / ab.squaredNorm(), 0.0, 1.0);
    run.worstLineGap = std::max(run.worstLineGap, (x - (a + along * ab)).norm());
    const vpThetaUVector tu((wMc.inverse() * wMd).getRotationMatrix());
    const Eigen::Vector3d u(tu[0], tu[1], tu[2]);
    if (u.norm() > 1e-3)
      run.worstAxisGap =
          std::max(run.worstAxisGap, std::acos(std::clamp(u.normalized().dot(axis0), -1.0, 1.0)));
  }
  const vpHomogeneousMatrix cMd = wMc.inverse() * wMd;
  run.finalTranslation = cMd.getTranslationVector().frobeniusNorm();
  run.finalRotationDeg = vpThetaUVector(cMd.getRotationMatrix()).getTheta() * 180.0 / M_PI;
  return run;
}

} // namespace

TEST(StructureFinalServo, ReachesTheDesiredPoseWithAStraightImagePathAndAFixedAxis) {
  const vpHomogeneousMatrix wMd(0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
  const vpHomogeneousMatrix start(0.25, -0.1, -0.3, 0.2, -0.5, 0.3); // 0.4 m, 35 degrees away
  const LoopRun r = closedLoop(start, wMd, 1.0, 400);
  EXPECT_LT(r.finalTranslation, 1e-5);
  EXPECT_LT(r.finalRotationDeg, 1e-4);
  EXPECT_LT(r.worstLineGap, 2e-3); // normalized units: straight up to the time step
  EXPECT_LT(r.worstAxisGap, 1e-6);
}

TEST(StructureFinalServo, AWrongAssumedDistanceStillConverges) {
  const vpHomogeneousMatrix wMd(0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
  const vpHomogeneousMatrix start(0.2, 0.1, -0.25, -0.1, 0.4, -0.2);
  for (double assumed : {0.5, 2.0}) {
    const LoopRun r = closedLoop(start, wMd, assumed, 800);
    EXPECT_LT(r.finalTranslation, 1e-4) << "assumed distance " << assumed;
    EXPECT_LT(r.finalRotationDeg, 1e-3) << "assumed distance " << assumed;
  }
}

TEST(StructureFinalServo, AReferencePointBehindACameraIsRefused) {
  StructureFinalServo servo({1.0, 1.0});
  Vector6 X = Vector6::Zero();
  EXPECT_THROW(servo.twist(X, Eigen::Vector3d(0.0, 0.0, -1.0)), InvalidInput);
  X(2) = 2.0; // the desired camera 2 d_N behind the current one: the point is behind the current camera
  EXPECT_THROW(servo.twist(X, Eigen::Vector3d(0.0, 0.0, 1.0)), InvalidInput);
  X(2) = std::nan("");
  EXPECT_THROW(servo.twist(X, Eigen::Vector3d(0.0, 0.0, 1.0)), InvalidInput);
}
