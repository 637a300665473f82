// Collineation geometry against the ground truth of a synthetic plane, ViSP and OpenCV.
#include "synthetic.hpp"

#include "vmserv/geometry/collineation.hpp"
#include "vmserv/geometry/homography.hpp"

#include <gtest/gtest.h>
#include <opencv2/calib3d.hpp>
#include <opencv2/core/eigen.hpp>
#include <visp3/core/vpExponentialMap.h>

using namespace vmserv;
using vmserv::test::downPose;
using vmserv::test::PlanarScene;

namespace {

double rotationAngleDeg(const Eigen::Matrix3d &A, const Eigen::Matrix3d &B) {
  return thetaU(A.transpose() * B).norm() * 180.0 / M_PI;
}

double angleDeg(const Eigen::Vector3d &a, const Eigen::Vector3d &b) {
  return std::atan2(a.cross(b).norm(), a.dot(b)) * 180.0 / M_PI;
}

struct TwoViews {
  vpHomogeneousMatrix wMa, wMb;
  PlanarMotion truth; // aMb with normal in b
  double db;
};

TwoViews makeViews(std::mt19937 &rng) {
  std::uniform_real_distribution<double> U(-1.0, 1.0);
  TwoViews v;
  v.wMa =
      downPose(0.1 * U(rng), 0.1 * U(rng), 0.8 + 0.1 * U(rng), 0.6 * U(rng), 0.15 * U(rng), 0.15 * U(rng));
  v.wMb =
      downPose(0.1 * U(rng), 0.1 * U(rng), 0.8 + 0.1 * U(rng), 0.6 * U(rng), 0.15 * U(rng), 0.15 * U(rng));
  const vpHomogeneousMatrix aMb = v.wMa.inverse() * v.wMb;
  Eigen::Vector3d nb;
  test::planeInCamera(v.wMb, nb, v.db);
  const Eigen::Matrix4d M = test::toEigen(aMb);
  v.truth.R = M.topLeftCorner<3, 3>();
  v.truth.tOverD = M.topRightCorner<3, 1>() / v.db;
  v.truth.n = nb;
  return v;
}

} // namespace

TEST(Collineation, RobustEstimateRecoversMotionWithNoiseAndOutliers) {
  std::mt19937 rng(7);
  std::normal_distribution<double> noise(0.0, 0.5);
  std::uniform_real_distribution<double> anywhere(0.0, 640.0);
  for (int trial = 0; trial < 20; ++trial) {
    const TwoViews v = makeViews(rng);
    const PlanarScene scene = PlanarScene::random(200, 0.25, 100 + trial);
    Points2 pa = test::project(scene.cam, v.wMa, scene.points);
    Points2 pb = test::project(scene.cam, v.wMb, scene.points);
    const int nOut = static_cast<int>(0.3 * pa.rows());
    for (Eigen::Index i = 0; i < pa.rows(); ++i) {
      pa(i, 0) += noise(rng);
      pa(i, 1) += noise(rng);
      pb(i, 0) += noise(rng);
      pb(i, 1) += noise(rng);
      if (i < nOut) { // gross outliers
        pa(i, 0) = anywhere(rng);
        pa(i, 1) = 0.75 * anywhere(rng);
      }
    }
    RansacOptions opt;
    opt.seed = trial;
    const HomographyFit fit = estimateHomography(pb, pa, opt);
    EXPECT_LE(fit.maxErrorPx, opt.thresholdPx);
    EXPECT_GE(fit.numInliers, 0.65 * pa.rows());
    for (int i = 0; i < nOut; ++i) // an outlier can only be accepted by chance, close to the truth
      if (fit.inliers[i])
        EXPECT_LE(transferErrors(fit.aGb, pb.middleRows(i, 1), pa.middleRows(i, 1))(0), opt.thresholdPx);
    const Eigen::Matrix3d H = metricFromPixel(fit.aGb, scene.cam);
    DecompositionPrior prior;
    prior.normal = Eigen::Vector3d(0, 0, 1);
    const PlanarMotion s = decomposeCollineation(H, prior);
    EXPECT_LT(rotationAngleDeg(s.R, v.truth.R), 0.5) << "trial " << trial;
    EXPECT_LT(angleDeg(s.tOverD, v.truth.tOverD), 2.0) << "trial " << trial;
    EXPECT_NEAR(s.tOverD.norm(), v.truth.tOverD.norm(), 0.05 * v.truth.tOverD.norm() + 2e-3);
  }
}

TEST(Collineation, DecompositionAgreesWithOpenCV) {
  std::mt19937 rng(11);
  for (int trial = 0; trial < 50; ++trial) {
    const TwoViews v = makeViews(rng);
    const Eigen::Matrix3d H = collineationFromMotion(v.truth);
    const CameraIntrinsics cam;
    const Eigen::Matrix3d G = pixelFromMetric(H, cam);
    cv::Mat Gcv, Kcv;
    cv::eigen2cv(G, Gcv);
    cv::eigen2cv(cam.K(), Kcv);
    std::vector<cv::Mat> Rs, ts, ns;
    cv::decomposeHomographyMat(Gcv, Kcv, Rs, ts, ns);
    const std::vector<PlanarMotion> ours = decomposeCollineationAll(H);
    ASSERT_FALSE(ours.empty()) << H << "\n n " << v.truth.n.transpose() << " t "
                               << v.truth.tOverD.transpose();
    // Every physically valid solution of ours is one of OpenCV's four.
    for (const PlanarMotion &s : ours) {
      bool found = false;
      for (std::size_t k = 0; k < Rs.size(); ++k) {
        Eigen::Matrix3d R;
        Eigen::Vector3d t, n;
        cv::cv2eigen(Rs[k], R);
        cv::cv2eigen(ts[k], t);
        cv::cv2eigen(ns[k], n);
        if ((R - s.R).norm() < 1e-6 && (t - s.tOverD).norm() < 1e-6 && (n - s.n).norm() < 1e-6)
          found = true;
      }
      EXPECT_TRUE(found) << "trial " << trial;
    }
    // And the true solution is among ours; the normal prior picks it.
    DecompositionPrior prior;
    prior.normal = v.truth.n;
    const PlanarMotion s = decomposeCollineation(H, prior);
    EXPECT_LT(rotationAngleDeg(s.R, v.truth.R), 1e-6);
    EXPECT_LT((s.tOverD - v.truth.tOverD).norm(), 1e-8);
    EXPECT_LT((s.n - v.truth.n).norm(), 1e-8);
  }
}

TEST(Collineation, ContinuityPriorFollowsThePreviousSolution) {
  std::mt19937 rng(3);
  const TwoViews v = makeViews(rng);
  DecompositionPrior prior;
  prior.previous = v.truth;
  // A slightly different motion: continuity must keep the same branch.
  PlanarMotion moved = v.truth;
  moved.tOverD += Eigen::Vector3d(0.002, -0.001, 0.001);
  const PlanarMotion s = decomposeCollineation(collineationFromMotion(moved), prior);
  EXPECT_LT((s.n - v.truth.n).norm(), 1e-2);
  EXPECT_LT((s.tOverD - moved.tOverD).norm(), 1e-8);
}

TEST(Collineation, DepthRatioMatchesSyntheticDepths) {
  std::mt19937 rng(5);
  for (int trial = 0; trial < 10; ++trial) {
    const TwoViews v = makeViews(rng);
    const PlanarScene scene = PlanarScene::random(30, 0.2, trial);
    const Points2 ma = scene.cam.toMetric(test::project(scene.cam, v.wMa, scene.points));
    const Eigen::VectorXd rho = depthRatios(v.truth, ma);
    const Eigen::VectorXd Z = test::depths(v.wMa, scene.points);
    for (Eigen::Index i = 0; i < Z.size(); ++i)
      EXPECT_NEAR(rho(i), Z(i) / v.db, 1e-9);
  }
}

TEST(Collineation, CompositionOfFiveTransfersWithinOnePixel) {
  // Six views along a route; each consecutive collineation estimated from noisy matches.
  const CameraIntrinsics cam;
  std::vector<vpHomogeneousMatrix> poses;
  for (int k = 0; k <= 5; ++k)
    poses.push_back(downPose(0.06 * k, 0.03 * std::sin(k), 0.8 + 0.02 * k, 0.1 * k, 0.02 * k, -0.01 * k));
  std::mt19937 rng(1);
  std::normal_distribution<double> noise(0.0, 0.5);
  std::vector<Eigen::Matrix3d> chain;
  for (int k = 0; k < 5; ++k) {
    // Points seen by both k and k+1: around the midpoint of the two views.
    PlanarScene s = PlanarScene::random(150, 0.18, 50 + k);
    for (auto &p : s.points)
      p += Eigen::Vector3d(0.06 * k + 0.03, 0.0, 0.0);
    Points2 a = test::project(cam, poses[k], s.points), b = test::project(cam, poses[k + 1], s.points);
    for (Eigen::Index i = 0; i < a.rows(); ++i)
      for (int c = 0; c < 2; ++c) {
        a(i, c) += noise(rng);
        b(i, c) += noise(rng);
      }
    chain.push_back(metricFromPixel(estimateHomography(b, a).aGb, cam));
  }
  const Eigen::Matrix3d H05 = composeChain(chain);
  // Points seen by view 5 transferred to view 0 land on their true projection in view 0.
  PlanarScene far = PlanarScene::random(40, 0.15, 99);
  for (auto &p : far.points)
    p += Eigen::Vector3d(0.15, 0.0, 0.0);
  const Points2 in5 = cam.toMetric(test::project(cam, poses[5], far.points));
  const Points2 got = cam.toPixels(transferPoints(H05, in5));
  const Points2 truth = test::project(cam, poses[0], far.points);
  const double worst = (got - truth).rowwise().norm().maxCoeff();
  EXPECT_LT(worst, 1.0);
}

TEST(Collineation, PartialPoseDrivesTheCameraToTheGoal) {
  // T = -lambda X, integrated with ViSP's exponential map, converges to the desired pose.
  vpHomogeneousMatrix wMd = downPose(0.3, 0.1, 0.8, 0.4);
  vpHomogeneousMatrix wMc = downPose(0.0, 0.0, 0.9, -0.3, 0.1, -0.05);
  Eigen::Vector3d nd;
  double dd;
  test::planeInCamera(wMd, nd, dd);
  for (int it = 0; it < 400; ++it) {
    const Eigen::Matrix4d cMd = test::toEigen(wMc.inverse() * wMd);
    PlanarMotion s;
    s.R = cMd.topLeftCorner<3, 3>();
    s.tOverD = cMd.topRightCorner<3, 1>() / dd;
    s.n = nd;
    const Vector6 X = partialPose(s);
    vpColVector v(6);
    for (int i = 0; i < 6; ++i)
      v[i] = -1.0 * X(i) * (i < 3 ? dd : 1.0);
    wMc = wMc * vpExponentialMap::direct(v, 0.05);
  }
  const vpHomogeneousMatrix err = wMd.inverse() * wMc;
  EXPECT_LT(err.getTranslationVector().frobeniusNorm(), 1e-4);
  EXPECT_LT(thetaU(test::toEigen(err).topLeftCorner<3, 3>()).norm(), 1e-4);
}

TEST(Collineation, BadInputIsRefusedWithAReason) {
  Points2 four(4, 2), three(3, 2);
  four << 0, 0, 10, 0, 0, 10, 10, 10;
  three << 0, 0, 10, 0, 0, 10;
  auto expectMessage = [](auto fn, const std::string &what) {
    try {
      fn();
      FAIL() << "no exception, expected: " << what;
    } catch (const InvalidInput &e) {
      EXPECT_NE(std::string(e.what()).find(what), std::string::npos) << e.what();
    }
  };
  expectMessage([&] { estimateHomography(three, three); }, "need at least 4, got 3");
  Points2 line(6, 2);
  line << 0, 0, 1, 1, 2, 2, 3, 3, 4, 4, 5, 5;
  expectMessage([&] { estimateHomography(line, line); }, "collinear");
  Points2 rep(5, 2);
  rep << 1, 1, 1, 1, 1, 1, 2, 5, 2, 5;
  expectMessage([&] { estimateHomography(rep, rep); }, "fewer than 4 distinct points");
  Points2 nan = four;
  nan(2, 1) = std::numeric_limits<double>::quiet_NaN();
  expectMessage([&] { estimateHomography(nan, four); }, "points_b: non-finite value (NaN or Inf) at row 2");
  expectMessage([&] { estimateHomography(four, three); }, "points_b has 4 rows but points_a has 3");
  // Random correspondences: no consensus.
  std::mt19937 rng(2);
  std::uniform_real_distribution<double> U(0, 500);
  Points2 ra(40, 2), rb(40, 2);
  for (int i = 0; i < 40; ++i) {
    ra(i, 0) = U(rng);
    ra(i, 1) = U(rng);
    rb(i, 0) = U(rng);
    rb(i, 1) = U(rng);
  }
  RansacOptions strict;
  strict.minInliers = 12;
  strict.thresholdPx = 1.0;
  expectMessage([&] { estimateHomography(rb, ra, strict); }, "no consensus");
  expectMessage([&] { normalizeCollineation(Eigen::Matrix3d::Zero()); }, "singular");
}

TEST(Collineation, ManyOutliersDoNotEndTheSearchAfterOneSample) {
  // 120 correspondences of a plane among 600: the first samples hold outliers and only their own
  // 4 points agree, for which the adaptive number of samples (about 2.3e9) exceeds an int; the
  // search must still run to its bound and find the plane.
  std::mt19937 rng(5);
  const TwoViews v = makeViews(rng);
  const PlanarScene scene = PlanarScene::random(600, 0.25, 21);
  Points2 pa = test::project(scene.cam, v.wMa, scene.points);
  const Points2 pb = test::project(scene.cam, v.wMb, scene.points);
  std::uniform_real_distribution<double> anywhere(0.0, 640.0);
  const int nOut = 480;
  for (int i = 0; i < nOut; ++i) {
    pa(i, 0) = anywhere(rng);
    pa(i, 1) = 0.75 * anywhere(rng);
  }
  RansacOptions opt;
  opt.maxIterations = 20000;
  opt.minInliers = 12;
  const HomographyFit fit = estimateHomography(pb, pa, opt);
  EXPECT_GE(fit.numInliers, 115);
  EXPECT_GT(fit.iterations, 1);
  int wrong = 0;
  for (int i = 0; i < nOut; ++i)
    wrong += fit.inliers[i] ? 1 : 0;
  EXPECT_LE(wrong, 3);
}

TEST(Collineation, TheRobustEstimateIsTheDltOfItsConsensus) {
  // the samples' hypotheses only choose the consensus: the estimate returned is ViSP's DLT of the
  // inliers, to the bit, and every inlier (and no other point) lies within the threshold of it
  std::mt19937 rng(13);
  std::normal_distribution<double> noise(0.0, 0.6);
  std::uniform_real_distribution<double> anywhere(0.0, 640.0);
  for (int trial = 0; trial < 10; ++trial) {
    const TwoViews v = makeViews(rng);
    const PlanarScene scene = PlanarScene::random(150, 0.25, 300 + trial);
    Points2 pa = test::project(scene.cam, v.wMa, scene.points);
    const Points2 pb = test::project(scene.cam, v.wMb, scene.points);
    for (Eigen::Index i = 0; i < pa.rows(); ++i) {
      pa(i, 0) += i < 4 * trial ? anywhere(rng) : noise(rng);
      pa(i, 1) += noise(rng);
    }
    RansacOptions opt;
    opt.seed = 50 + trial;
    const HomographyFit fit = estimateHomography(pb, pa, opt);
    Points2 ib(fit.numInliers, 2), ia(fit.numInliers, 2);
    Eigen::Index k = 0;
    for (Eigen::Index i = 0; i < pa.rows(); ++i)
      if (fit.inliers[i]) {
        ib.row(k) = pb.row(i);
        ia.row(k++) = pa.row(i);
      }
    EXPECT_EQ(fit.aGb, homographyDLT(ib, ia)) << "trial " << trial;
    const Eigen::VectorXd e = transferErrors(fit.aGb, pb, pa);
    for (Eigen::Index i = 0; i < pa.rows(); ++i)
      EXPECT_EQ(fit.inliers[i], e(i) <= opt.thresholdPx) << "trial " << trial << " row " << i;
  }
}

TEST(Collineation, SeededEstimationIsRepeatable) {
  std::mt19937 rng(9);
  const TwoViews v = makeViews(rng);
  const PlanarScene scene = PlanarScene::random(100, 0.25, 4);
  Points2 pa = test::project(scene.cam, v.wMa, scene.points);
  const Points2 pb = test::project(scene.cam, v.wMb, scene.points);
  for (int i = 0; i < 30; ++i)
    pa(i, 0) += 40.0;
  const HomographyFit f1 = estimateHomography(pb, pa), f2 = estimateHomography(pb, pa);
  EXPECT_EQ(f1.inliers, f2.inliers);
  EXPECT_EQ((f1.aGb - f2.aGb).norm(), 0.0);
  EXPECT_EQ(f1.numInliers, 70);
}

TEST(Collineation, DecompositionWithAKnownNormalIsExactEvenForTinyMotions) {
  std::mt19937 rng(21);
  for (int trial = 0; trial < 20; ++trial) {
    TwoViews v = makeViews(rng);
    if (trial % 2) // a tiny translation: the general decomposition's normal is undetermined
      v.truth.tOverD *= 1e-4;
    const PlanarMotion s = decomposeWithNormal(collineationFromMotion(v.truth), v.truth.n);
    EXPECT_LT(rotationAngleDeg(s.R, v.truth.R), 1e-6);
    EXPECT_LT((s.tOverD - v.truth.tOverD).norm(), 1e-9);
  }
}
