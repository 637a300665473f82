// The visibility potential, the interaction matrix and the law's sign, against finite differences,
// ViSP's point interaction matrix and the true motion of the image points.
#include "synthetic.hpp"

#include "vmserv/control/controller.hpp"
#include "vmserv/control/interaction.hpp"
#include "vmserv/control/potential.hpp"
#include "vmserv/control/visibility_potential_law.hpp"
#include "vmserv/geometry/collineation.hpp"

#include <gtest/gtest.h>
#include <visp3/core/vpExponentialMap.h>
#include <visp3/visual_features/vpFeaturePoint.h>

using namespace vmserv;

TEST(Potential, GradientMatchesFiniteDifferences) {
  const VisibilityPotential V = VisibilityPotential::freeArea(640, 480, 20.0, 1.3, 0.2);
  std::mt19937 rng(4);
  std::uniform_real_distribution<double> U(-300.0, 900.0);
  Points2 p(200, 2);
  for (int i = 0; i < 200; ++i) {
    p(i, 0) = U(rng);
    p(i, 1) = U(rng);
  }
  Points2 grad;
  V.evaluate(p, &grad);
  const double h = 1e-5;
  for (int i = 0; i < 200; ++i)
    for (int c = 0; c < 2; ++c) {
      Points2 a = p.middleRows(i, 1), b = a;
      a(0, c) += h;
      b(0, c) -= h;
      const double fd = (V.evaluate(a) - V.evaluate(b)) / (2 * h);
      EXPECT_NEAR(grad(i, c), fd, 1e-5 * std::max(1.0, std::abs(fd)));
    }
}

TEST(Potential, NearlyNullInsideAndLinearOutside) {
  const VisibilityPotential V = VisibilityPotential::freeArea(640, 480, 0.0, 1.0, 0.5);
  // inside: each border contributes about -1/(k pi^2) and the gradient vanishes
  Points2 in(1, 2);
  in << 320, 240;
  Points2 g;
  EXPECT_NEAR(V.evaluate(in, &g), -4.0 / (M_PI * M_PI), 2e-3);
  EXPECT_LT(g.norm(), 1e-2);
  // far to the right: slope 1 along u
  Points2 out(1, 2);
  out << 639 + 200, 240;
  V.evaluate(out, &g);
  EXPECT_NEAR(g(0, 0), 1.0, 1e-3);
  EXPECT_NEAR(g(0, 1), 0.0, 1e-3);
  // the t terms of opposite borders cancel in the gradient
  const VisibilityPotential W = VisibilityPotential::freeArea(640, 480, 0.0, 1.0, -0.3);
  Points2 gw;
  W.evaluate(out, &gw);
  EXPECT_NEAR((g - gw).norm(), 0.0, 1e-12);
}

TEST(Interaction, MatchesVispPointInteractionAtTrueDepth) {
  std::mt19937 rng(8);
  const vpHomogeneousMatrix wMc = test::downPose(0.1, -0.05, 0.85, 0.3, 0.1, -0.08);
  const test::PlanarScene scene = test::PlanarScene::random(20, 0.3, 3);
  const CameraIntrinsics &cam = scene.cam;
  const Points2 m = cam.toMetric(test::project(cam, wMc, scene.points));
  const Eigen::VectorXd Z = test::depths(wMc, scene.points);
  const double d = 0.8; // any positive plane distance: rho = Z / d
  const Eigen::MatrixXd L = interactionMatrix(m, Z / d, d);
  for (Eigen::Index j = 0; j < m.rows(); ++j) {
    vpFeaturePoint s;
    s.buildFrom(m(j, 0), m(j, 1), Z(j));
    const vpMatrix Lv = s.interaction();
    for (int r = 0; r < 2; ++r)
      for (int c = 0; c < 6; ++c)
        EXPECT_NEAR(L(2 * j + r, c), Lv[r][c], 1e-12);
  }
  EXPECT_THROW(interactionMatrix(m, -Z, d), InvalidInput);
}

TEST(ControlLaw, PointJustOutsideTheRightBorderIsPulledIn) {
  // Points of a plane 0.8 m below a camera looking down, just outside the right border: the real
  // law (VisibilityPotentialLaw), applied for one step with the exponential map, moves them left
  // and lowers V, in the paper's mode and in the default one.
  const CameraIntrinsics cam;
  const VisibilityPotential V = VisibilityPotential::freeArea(cam.width, cam.height, 20.0);
  const vpHomogeneousMatrix wMc = test::downPose(0.0, 0.0, 0.8);
  std::vector<Eigen::Vector3d> world;
  for (int i = 0; i < 6; ++i) {
    const double u = V.uMax + 15.0 + 3.0 * i, v = 150.0 + 30.0 * i;
    world.emplace_back((u - cam.u0) / cam.px * 0.8, -(v - cam.v0) / cam.py * 0.8, 0.0);
  }
  const Points2 p0 = test::project(cam, wMc, world);
  for (int i = 0; i < 6; ++i)
    ASSERT_GT(p0(i, 0), V.uMax);
  const Points2 m0 = cam.toMetric(p0);
  const Eigen::VectorXd Z = test::depths(wMc, world);
  const Eigen::MatrixXd L = interactionMatrix(m0, Z / 0.8, 0.8);
  ViewToImage view; // the camera faces the plane at the reference altitude: nothing to hold
  for (ControlMode mode : {ControlMode::Paper, ControlMode::Default}) {
    PotentialLawParams lp;
    lp.mode = mode;
    lp.eps = 1e-5;
    const VisibilityPotentialLaw law(V, cam, lp);
    Eigen::VectorXd grad;
    const double V0 = law.potential(p0, grad);
    double cond = 0.0;
    Vector6 T = law.twist(L, grad, view, cond);
    saturateTwist(T, 0.1, 0.4);
    vpColVector v(6);
    for (int i = 0; i < 6; ++i)
      v[i] = T(i);
    const vpHomogeneousMatrix wMc1 = wMc * vpExponentialMap::direct(v, 0.04);
    const Points2 p1 = test::project(cam, wMc1, world);
    const char *name = mode == ControlMode::Paper ? "paper" : "default";
    for (int i = 0; i < 6; ++i)
      EXPECT_LT(p1(i, 0), p0(i, 0)) << name << " point " << i;
    EXPECT_LT(V.evaluate(p1), V0) << name;
    EXPECT_GT(T(0), 0.0) << name; // the camera moves toward +x (the points' side)
  }
}

TEST(ControlLaw, SaturationKeepsDirectionAndBounds) {
  Vector6 T;
  T << 0.3, -0.4, 0.0, 0.0, 0.0, 2.0;
  const Vector6 before = T;
  const double s = saturateTwist(T, 0.1, 0.5);
  EXPECT_NEAR(s, 0.2, 1e-12); // the linear part is the tighter bound: 0.1 / 0.5
  EXPECT_LE(T.head<3>().norm(), 0.1 + 1e-12);
  EXPECT_LE(T.tail<3>().norm(), 0.5 + 1e-12);
  EXPECT_NEAR((T.normalized() - before.normalized()).norm(), 0.0, 1e-12);
  Vector6 bad = Vector6::Constant(std::numeric_limits<double>::quiet_NaN());
  EXPECT_EQ(saturateTwist(bad, 0.1, 0.5), 0.0);
  EXPECT_TRUE(bad.isZero());
}
