// The homography view geometry against the true collineations, poses and depths of a synthetic
// planar scene: direct, composed and fallback estimates, outlier flags, predictions, the partial
// pose and the depth ratios.
#include "synthetic_path.hpp"

#include "vmserv/control/homography_view_geometry.hpp"

#include <gtest/gtest.h>

using namespace vmserv;

namespace {

test::SyntheticPath makePath() {
  return test::SyntheticPath(test::PlanarScene::random(3000, 1.5, 11), test::routeAlongX(5, 0.25));
}

} // namespace

TEST(HomographyViewGeometry, DirectAndComposedCollineationsMatchTheTrueOnes) {
  const test::SyntheticPath sp = makePath();
  const vpHomogeneousMatrix now = test::downPose(0.3, 0.02, 0.82, 0.05, 0.02, -0.01);
  HomographyViewGeometry geometry(sp.path, {});
  // tracks of images 1 and 2 only: those are estimated directly, the others composed
  TrackSet tracks = sp.tracksAt(now, 1);
  const TrackSet more = sp.tracksAt(now, 2);
  for (std::size_t k = 0; k < more.size(); ++k)
    if (sp.path.rowOf(1, more.ids[k]) < 0)
      tracks.add(more.ids[k], more.points[k], 2);
  const GeometryUpdate g = geometry.update(tracks, 0, sp.path.last());
  EXPECT_GE(g.numDirect, 2);
  ASSERT_TRUE(geometry.isDirect(1));
  ASSERT_TRUE(geometry.isDirect(2));
  for (int i = 0; i < sp.path.numImages(); ++i) {
    ASSERT_TRUE(geometry.known(i));
    const Eigen::Matrix3d truth = test::trueCollineation(sp.scene.cam, now, sp.poses[i]);
    EXPECT_LT(test::transferGap(*geometry.collineation(i), truth), 1e-3) << "image " << i;
  }
  EXPECT_EQ(std::count(g.outlier.begin(), g.outlier.end(), 1), 0);
  // the prediction of a path point is where the true camera sees it
  const Points2 truePix = test::project(sp.scene.cam, now, sp.scene.points);
  for (int row = 0; row < 20; ++row) {
    Eigen::Vector2d p;
    ASSERT_TRUE(geometry.predict(4, row, p));
    EXPECT_NEAR((p - truePix.row(sp.path.image(4).ids[row]).transpose()).norm(), 0.0, 1e-3);
  }
}

TEST(HomographyViewGeometry, OnlyTheImagesAskedForAreEstimatedWhenTheyCanBe) {
  const test::SyntheticPath sp = makePath();
  const vpHomogeneousMatrix now = test::downPose(0.37, 0.0, 0.8);
  HomographyViewGeometry geometry(sp.path, {});
  const TrackSet tracks = sp.tracksAt(now, 1);
  const GeometryUpdate g = geometry.update(tracks, 2, 2); // image 2 shares many of image 1's points
  EXPECT_EQ(g.numDirect, 1);
  EXPECT_TRUE(geometry.isDirect(2));
  EXPECT_FALSE(geometry.isDirect(1));
  EXPECT_LT(
      test::transferGap(*geometry.collineation(1), test::trueCollineation(sp.scene.cam, now, sp.poses[1])),
      1e-3);
}

TEST(HomographyViewGeometry, FallbackWhenNoImageHasNhPoints) {
  const test::SyntheticPath sp = makePath();
  const vpHomogeneousMatrix now = test::downPose(0.5, -0.03, 0.78, -0.1);
  HomographyGeometryParams p;
  p.nH = 100000; // no image can be estimated on its own points
  HomographyViewGeometry geometry(sp.path, p);
  TrackSet tracks = sp.tracksAt(now, 1);
  const TrackSet ahead = sp.tracksAt(now, 3);
  for (std::size_t k = 0; k < ahead.size(); ++k)
    if (sp.path.rowOf(1, ahead.ids[k]) < 0)
      tracks.add(ahead.ids[k], ahead.points[k], 3);
  const GeometryUpdate g = geometry.update(tracks, 0, sp.path.last());
  ASSERT_EQ(g.numDirect, 1);
  for (int i = 0; i < sp.path.numImages(); ++i)
    EXPECT_LT(
        test::transferGap(*geometry.collineation(i), test::trueCollineation(sp.scene.cam, now, sp.poses[i])),
        1e-3)
        << "image " << i;
}

TEST(HomographyViewGeometry, OutlierTracksAreFlaggedAndAFailureKeepsThePreviousEstimate) {
  const test::SyntheticPath sp = makePath();
  const vpHomogeneousMatrix now = test::downPose(0.25, 0.0, 0.8);
  HomographyViewGeometry geometry(sp.path, {});
  TrackSet tracks = sp.tracksAt(now, 1);
  for (std::size_t k = 0; k < tracks.size(); k += 10)
    tracks.points[k].x += 25.0f;
  const GeometryUpdate g = geometry.update(tracks, 1, 1);
  for (std::size_t k = 0; k < tracks.size(); ++k)
    EXPECT_EQ(g.outlier[k] != 0, k % 10 == 0) << "track " << k;
  const Eigen::Matrix3d before = *geometry.collineation(1);
  TrackSet few;
  for (int k = 0; k < 5; ++k)
    few.add(tracks.ids[k], tracks.points[k], 1);
  EXPECT_EQ(geometry.update(few, 0, sp.path.last()).numDirect, 0);
  EXPECT_TRUE(geometry.collineation(1)->isApprox(before));
}

TEST(HomographyViewGeometry, PartialPoseAndDepthRatiosMatchThePoses) {
  const test::SyntheticPath sp = makePath();
  const vpHomogeneousMatrix now = test::downPose(0.55, 0.04, 0.86, 0.12, 0.03, -0.02);
  HomographyViewGeometry geometry(sp.path, {});
  geometry.update(sp.tracksAt(now, 2), 2, 2);
  std::string why;
  const std::optional<ViewToImage> view = geometry.viewTo(2, why);
  ASSERT_TRUE(view) << why;
  EXPECT_LT((view->partialPose - test::truePartialPose(now, sp.poses[2])).norm(), 1e-6);
  Eigen::Vector3d nt, n2;
  double dt, d2;
  test::planeInCamera(now, nt, dt);
  test::planeInCamera(sp.poses[2], n2, d2);
  EXPECT_LT((view->planeNormal - nt).norm(), 1e-6);
  EXPECT_NEAR(view->distanceRatio, dt / d2, 1e-6);
  const Points2 metric = sp.scene.cam.toMetric(test::project(sp.scene.cam, now, sp.scene.points)).topRows(50);
  const Eigen::VectorXd Z = test::depths(now, sp.scene.points).head(50);
  const Eigen::VectorXd rho = geometry.depthRatios(2, {}, metric);
  EXPECT_LT((rho - Z / d2).cwiseAbs().maxCoeff(), 1e-6);
  // a view not asked for this frame has no depth ratios
  EXPECT_THROW(geometry.depthRatios(3, {}, metric), InvalidInput);
}

TEST(HomographyViewGeometry, AViewPreparedAheadIsTheViewAndOtherwiseLeavesNoTrace) {
  // two geometries through the same frames: one prepares views ahead (right or wrong image), one
  // does not; every answer is the same, and so is every later decomposition (the continuity state)
  const test::SyntheticPath sp = makePath();
  HomographyViewGeometry plain(sp.path, {}), ahead(sp.path, {});
  const vpHomogeneousMatrix frames[] = {
      test::downPose(0.30, 0.02, 0.82, 0.05, 0.02, -0.01), test::downPose(0.33, 0.03, 0.81, 0.04, 0.02, 0.00),
      test::downPose(0.36, 0.02, 0.80, 0.03, 0.01, 0.01), test::downPose(0.39, 0.01, 0.80, 0.02, 0.01, 0.01)};
  for (int f = 0; f < 4; ++f) {
    const TrackSet tracks = sp.tracksAt(frames[f], 2);
    plain.update(tracks, 1, 3);
    ahead.update(tracks, 1, 3);
    ahead.prepareView(f % 2 ? 3 : 2); // frames 1 and 3: an image the law does not ask
    std::string whyPlain, whyAhead;
    const auto a = plain.viewTo(2, whyPlain), b = ahead.viewTo(2, whyAhead);
    ASSERT_TRUE(a && b) << "frame " << f;
    EXPECT_EQ(a->partialPose, b->partialPose) << "frame " << f;
    EXPECT_EQ(a->planeNormal, b->planeNormal);
    EXPECT_EQ(a->distanceRatio, b->distanceRatio);
    ASSERT_TRUE(plain.motion(2) && ahead.motion(2));
    EXPECT_EQ(plain.motion(2)->R, ahead.motion(2)->R);
    EXPECT_EQ(plain.motion(3).has_value(), ahead.motion(3).has_value()); // 3 never asked: untouched
  }
  // a view prepared before an update is forgotten by it
  const TrackSet t1 = sp.tracksAt(test::downPose(0.45, 0.0, 0.8), 2),
                 t2 = sp.tracksAt(test::downPose(0.5, 0.01, 0.79, 0.0, 0.0, 0.02), 2);
  plain.update(t1, 1, 3);
  ahead.update(t1, 1, 3);
  ahead.prepareView(2); // for t1's collineations
  plain.update(t2, 1, 3);
  ahead.update(t2, 1, 3);
  std::string why;
  const auto a = plain.viewTo(2, why), b = ahead.viewTo(2, why);
  ASSERT_TRUE(a && b);
  EXPECT_EQ(a->partialPose, b->partialPose);
}

TEST(HomographyViewGeometry, TracksSquashedTowardALineNeverThrow) {
  // the tracks of image 1 squashed toward the line v = 240 by a factor down to 1e-12: the estimate
  // is degenerate (a collineation of rank close to 2) well before the points are collinear; an
  // update and the views to every image either succeed or fail with a reason, never throw
  const test::SyntheticPath sp = makePath();
  const TrackSet exact = sp.tracksAt(test::downPose(0.25, 0.0, 0.8), 1);
  for (double squash = 1e-2; squash >= 1e-12; squash /= 10.0) {
    TrackSet t = exact;
    for (cv::Point2f &p : t.points)
      p.y = static_cast<float>(240.0 + squash * (p.y - 240.0));
    HomographyViewGeometry geometry(sp.path, {});
    geometry.initializeAtStart();
    GeometryUpdate g;
    ASSERT_NO_THROW(g = geometry.update(t, 0, sp.path.last())) << "squash " << squash;
    for (int i = 0; i < sp.path.numImages(); ++i) {
      std::string why;
      std::optional<ViewToImage> v;
      ASSERT_NO_THROW(v = geometry.viewTo(i, why)) << "squash " << squash << ", image " << i;
      EXPECT_TRUE(v.has_value() || !why.empty());
      if (v)
        EXPECT_TRUE(v->partialPose.allFinite());
    }
  }
}

TEST(HomographyViewGeometry, AlmostSingularCompositionsAreUnknownNotThrown) {
  // a path whose collineations 0G1 = 1G2 squash the image by 1e-6: each is a collineation, and so
  // is their product 0G2 (1.1e-12 of the largest singular value left), but composed with a current
  // estimate, or in the metric form the decomposition reads, it is singular
  const test::SyntheticPath sp = makePath();
  std::vector<PathImage> images{sp.path.image(0), sp.path.image(1), sp.path.image(2)};
  const Eigen::Matrix3d squash = Eigen::Vector3d(1.0, 1.0, std::sqrt(1.1e-12)).asDiagonal();
  const ImagePathData path(images, {squash, squash}, sp.scene.cam);
  HomographyViewGeometry geometry(path, {});
  geometry.initializeAtStart();
  std::string why;
  std::optional<ViewToImage> v;
  ASSERT_NO_THROW(v = geometry.viewTo(2, why));
  EXPECT_TRUE(v.has_value() || !why.empty());
  // tracks of image 0 from a turned and tilted camera: tG_0 direct, tG_1 and tG_2 composed
  const TrackSet t = sp.tracksAt(test::downPose(0.05, 0.02, 0.8, 0.3, 0.05, 0.04), 0);
  GeometryUpdate g;
  ASSERT_NO_THROW(g = geometry.update(t, 0, 2));
  EXPECT_GE(g.numDirect, 1);
  EXPECT_TRUE(geometry.isDirect(0));
  EXPECT_TRUE(geometry.known(1));
  for (int i = 0; i < 3; ++i) {
    why.clear();
    ASSERT_NO_THROW(v = geometry.viewTo(i, why)) << "image " << i;
    EXPECT_TRUE(v.has_value() || !why.empty()) << "image " << i;
    if (v)
      EXPECT_TRUE(v->partialPose.allFinite()) << "image " << i;
  }
  EXPECT_TRUE(geometry.viewTo(0, why).has_value()) << why;
}
