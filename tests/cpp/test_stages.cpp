// The visibility stage, the matching-set selection, the visibility-potential law and the final
// servo, through their real code, against the truth of a synthetic planar scene (ViSP's
// exponential map moves the simulated camera).
#include "synthetic_path.hpp"

#include "vmserv/control/final_servo.hpp"
#include "vmserv/control/guided_matching.hpp"
#include "vmserv/control/homography_view_geometry.hpp"
#include "vmserv/control/interaction.hpp"
#include "vmserv/control/matching_set_selection.hpp"
#include "vmserv/control/visibility.hpp"
#include "vmserv/control/visibility_potential_law.hpp"

#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>
#include <visp3/core/vpExponentialMap.h>

using namespace vmserv;

namespace {

test::SyntheticPath makePath() {
  return test::SyntheticPath(test::PlanarScene::random(3000, 1.5, 5), test::routeAlongX(5, 0.25));
}

vpHomogeneousMatrix moved(const vpHomogeneousMatrix &wMc, const Vector6 &T, double dt) {
  vpColVector v(6);
  for (int i = 0; i < 6; ++i)
    v[i] = T(i);
  return wMc * vpExponentialMap::direct(v, dt);
}

} // namespace

TEST(Visibility, HysteresisAndCapacityRules) {
  const test::SyntheticPath sp = makePath();
  const VisibilityPotential free = VisibilityPotential::freeArea(640, 480, 20.0);
  VisibilityParams p;
  p.maxTracked = 8;
  const Visibility vis(sp.path, free, p);
  TrackSet t;
  t.add(sp.path.image(0).ids[0], {15.0f, 200.0f}, 0);  // outside C_free, within the hysteresis: kept
  t.add(sp.path.image(0).ids[1], {5.0f, 200.0f}, 0);   // beyond it: removed
  t.add(sp.path.image(0).ids[2], {300.0f, 470.0f}, 0); // beyond it at the bottom: removed
  EXPECT_EQ(vis.removeLeaving(t, 0), 2);
  ASSERT_EQ(t.size(), 1u);
  EXPECT_EQ(t.ids[0], sp.path.image(0).ids[0]);
  // nearly full (> 3/4 of 8): the points no image from `behind` on holds make room
  TrackSet full;
  int onlyInZero = 0;
  for (long id : sp.path.image(0).ids)
    if (full.size() < 7 && sp.path.lastImageOf(id) == 0) {
      full.add(id, {320.0f, 240.0f}, 0);
      ++onlyInZero;
    }
  ASSERT_EQ(onlyInZero, 7);
  EXPECT_EQ(vis.removeLeaving(full, 1), 7);
  TrackSet few = t;
  EXPECT_EQ(vis.removeLeaving(few, 1), 0); // not nearly full: kept
}

TEST(Visibility, ReprojectedPointsLandOnTheTruePixelAndRespectCapacity) {
  const test::SyntheticPath sp = makePath();
  const vpHomogeneousMatrix now = test::downPose(0.3, 0.01, 0.8, 0.03);
  HomographyViewGeometry geometry(sp.path, {});
  TrackSet t = sp.tracksAt(now, 1);
  geometry.update(t, 1, 1);
  const VisibilityPotential free = VisibilityPotential::freeArea(640, 480, 20.0);
  VisibilityParams p;
  p.refineRadius = 0; // no image to refine against
  p.maxTracked = 1000;
  const Visibility vis(sp.path, free, p);
  const std::size_t before = t.size();
  VisibilityChanges changes;
  vis.addEntering(t, geometry, cv::Mat(), 2, 0, changes);
  ASSERT_GT(changes.added, 0);
  const Points2 truth = test::project(sp.scene.cam, now, sp.scene.points);
  for (std::size_t k = before; k < t.size(); ++k) {
    EXPECT_TRUE(free.contains(t.points[k].x, t.points[k].y));
    EXPECT_NEAR(t.points[k].x, truth(t.ids[k], 0), 1e-2);
    EXPECT_NEAR(t.points[k].y, truth(t.ids[k], 1), 1e-2);
  }
  // the capacity bounds the additions
  TrackSet capped = sp.tracksAt(now, 1);
  p.maxTracked = static_cast<int>(capped.size()) + 3;
  VisibilityChanges c2;
  Visibility(sp.path, free, p).addEntering(capped, geometry, cv::Mat(), 2, 0, c2);
  EXPECT_EQ(c2.added, 3);
  EXPECT_EQ(static_cast<int>(capped.size()), p.maxTracked);
}

TEST(Visibility, GuidedRefinementFindsTheTruePixel) {
  // a textured path image, and the current frame: the same texture shifted by (3.4, -2.2) px
  cv::Mat path(480, 640, CV_8UC1), frame(480, 640, CV_8UC1);
  cv::RNG rng(3);
  cv::Mat noise(480, 640, CV_32F);
  rng.fill(noise, cv::RNG::UNIFORM, 0, 255);
  cv::GaussianBlur(noise, noise, cv::Size(0, 0), 2.0);
  noise.convertTo(path, CV_8U);
  const cv::Mat shift = (cv::Mat_<double>(2, 3) << 1, 0, 3.4, 0, 1, -2.2);
  cv::warpAffine(path, frame, shift, path.size(), cv::INTER_LINEAR);
  Eigen::Matrix3d G = Eigen::Matrix3d::Identity();
  G(0, 2) = 3.4;
  G(1, 2) = -2.2;
  Eigen::Matrix3d wrong = G; // an error of the warp in translation: the search recovers it
  wrong(0, 2) += 4.0;
  const Eigen::Vector2d m(300.0, 200.0);
  cv::Point2f p(static_cast<float>(m.x() + 3.4 + 4.0), static_cast<float>(m.y() - 2.2));
  ASSERT_TRUE(refineByGuidedMatching(path, wrong, m, p, frame, 8, 0.8));
  EXPECT_NEAR(p.x, m.x() + 3.4, 0.2);
  EXPECT_NEAR(p.y, m.y() - 2.2, 0.2);
  cv::Point2f off(5.0f, 5.0f); // the search window leaves the frame: refused
  EXPECT_FALSE(refineByGuidedMatching(path, G, Eigen::Vector2d(2, 2), off, frame, 8, 0.8));
}

TEST(MatchingSetSelection, IStarAndTheAttractedSetOnConstructedVisibility) {
  const test::SyntheticPath sp = makePath();
  const ImagePathData &path = sp.path;
  VisibleSet v;
  auto show = [&](int i, int count) {
    const std::vector<long> &M = path.matchingSet(i);
    for (int k = 0; k < count; ++k)
      v.positionOf[M[k]] = cv::Point2f(320.0f, 240.0f);
  };
  MatchingSetSelection sel(path, {ControlMode::Default, 6, 40});
  EXPECT_EQ(sel.iStar(v), -1);
  show(0, 6);
  show(1, 5);
  // M_1 shares points with M_0: count exactly
  const int i1 = v.count(path.matchingSet(1));
  EXPECT_EQ(sel.iStar(v), i1 >= 6 ? 1 : 0);
  v.positionOf.clear();
  show(2, 6);
  EXPECT_EQ(sel.iStar(v), v.count(path.matchingSet(3)) >= 6 ? 3 : 2);
  EXPECT_EQ(sel.attracted(2), 3);               // default: M_{i*+1}
  EXPECT_EQ(sel.attracted(3), path.last() - 1); // never beyond M_{N-1}
  MatchingSetSelection paper(path, {ControlMode::Paper, 6, 40});
  EXPECT_EQ(paper.attracted(2), 2);
  EXPECT_EQ(paper.attracted(-1), 0);
}

TEST(MatchingSetSelection, StallBreakerMovesTheAttractedSetOn) {
  const test::SyntheticPath sp = makePath();
  MatchingSetSelection sel(sp.path, {ControlMode::Default, 6, 3});
  EXPECT_EQ(sel.attracted(-1), 1);
  for (int k = 0; k < 4; ++k)
    sel.recordPotential(1, 10.0, false); // no decrease: 3 steps are allowed
  EXPECT_EQ(sel.attracted(-1), 1);
  sel.recordPotential(1, 10.0, false);
  EXPECT_EQ(sel.attracted(-1), 2);   // M_1 counts as reached: M_2 is attracted
  sel.recordPotential(2, 5.0, true); // all of M_2 visible: reached at once
  EXPECT_EQ(sel.attracted(-1), 3);
}

TEST(VisibilityPotentialLaw, TwistLowersThePotentialAndPredictsThePointMotion) {
  const test::SyntheticPath sp = makePath();
  const CameraIntrinsics &cam = sp.scene.cam;
  const VisibilityPotential free = VisibilityPotential::freeArea(640, 480, 20.0);
  const vpHomogeneousMatrix now = test::downPose(0.05, 0.03, 0.82, 0.04, 0.03, -0.02);
  HomographyViewGeometry geometry(sp.path, {});
  geometry.update(sp.tracksAt(now, 2, 30.0), 2, 2);
  const int a = 2, r = 3;
  const std::vector<long> &Ma = sp.path.matchingSet(a);
  for (ControlMode mode : {ControlMode::Default, ControlMode::Paper}) {
    PotentialLawParams lp;
    lp.mode = mode;
    const VisibilityPotentialLaw law(free, cam, lp);
    const AttractedFeatures f = law.features(Ma, r, sp.path, VisibleSet{}, geometry);
    ASSERT_EQ(f.ids.size(), Ma.size());
    // the features are the true positions of M_a's points in the current frame
    const Points2 truth = test::project(cam, now, sp.scene.points);
    for (std::size_t j = 0; j < f.ids.size(); ++j)
      EXPECT_LT((f.pixels.row(j) - truth.row(f.ids[j])).norm(), 1e-3);
    Eigen::VectorXd grad;
    const double V0 = law.potential(f.pixels, grad);
    ASSERT_GT(V0, 1.0); // M_a lies partly outside C_free
    std::string why;
    const std::optional<ViewToImage> view = geometry.viewTo(r, why);
    ASSERT_TRUE(view) << why;
    const Points2 metric = cam.toMetric(f.pixels);
    const Eigen::MatrixXd L =
        interactionMatrix(metric, geometry.depthRatios(r, f.ids, metric), lp.planeDistance);
    double cond = 0.0;
    Vector6 T = law.twist(L, grad, *view, cond);
    ASSERT_TRUE(T.allFinite());
    EXPECT_GT(cond, 0.0);
    saturateTwist(T, 0.1, 0.4);
    if (mode == ControlMode::Default)
      EXPECT_EQ(T(5), 0.0); // wz is not driven by the potential without potentialYaw
    const double dt = 0.04;
    const vpHomogeneousMatrix next = moved(now, T, dt);
    const Points2 after = test::project(cam, next, sp.scene.points);
    Points2 moved(f.ids.size(), 2);
    for (std::size_t j = 0; j < f.ids.size(); ++j)
      moved.row(j) = after.row(f.ids[j]);
    EXPECT_LT(free.evaluate(moved), V0) << (mode == ControlMode::Paper ? "paper" : "default");
    // the first-order prediction L T dt of the metric motion matches the true one
    const Eigen::VectorXd predicted = L * T * dt;
    const Points2 dm = cam.toMetric(moved) - metric;
    for (std::size_t j = 0; j < f.ids.size(); ++j) {
      EXPECT_NEAR(predicted(2 * j), dm(j, 0), 1e-5 + 0.05 * std::abs(dm(j, 0)));
      EXPECT_NEAR(predicted(2 * j + 1), dm(j, 1), 1e-5 + 0.05 * std::abs(dm(j, 1)));
    }
  }
}

TEST(FinalServo, ExponentialDecreaseToTheGoalAndConvergenceTest) {
  const vpHomogeneousMatrix goal = test::downPose(0.2, 0.1, 0.8, 0.3);
  vpHomogeneousMatrix cam = test::downPose(0.26, 0.06, 0.84, 0.42, 0.05, -0.03);
  FinalServoParams p;
  FinalServo servo(p);
  const double dt = 0.04;
  double previous = test::truePartialPose(cam, goal).norm();
  int steps = 0;
  for (; steps < 1000 && !servo.converges(test::truePartialPose(cam, goal)); ++steps) {
    const Vector6 X = test::truePartialPose(cam, goal);
    cam = moved(cam, servo.twist(X), dt);
    const double now = test::truePartialPose(cam, goal).norm();
    if (X.norm() > 1e-6) // exponential decrease: ||X|| shrinks by about exp(-lambda dt)
      EXPECT_NEAR(now / X.norm(), std::exp(-p.gain * dt), 0.01) << "step " << steps;
    previous = now;
  }
  ASSERT_TRUE(servo.converged());
  EXPECT_LT(steps, 1000);
  const vpHomogeneousMatrix err = goal.inverse() * cam;
  EXPECT_LT(err.getTranslationVector().frobeniusNorm(), 2e-3);
  // a single step below the thresholds is not convergence
  FinalServo fresh(p);
  EXPECT_FALSE(fresh.converges(Vector6::Zero()));
  EXPECT_FALSE(fresh.converges(Vector6::Constant(0.1)));
}
