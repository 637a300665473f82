// The non-planar view geometry against the true poses, projections and depths of a synthetic 3D
// scene (points spread in depth, cameras looking horizontally), and against the planar geometry
// on a planar path; the structure's checks in ImagePathData.
#include "synthetic_path.hpp"

#include "vmserv/control/homography_view_geometry.hpp"
#include "vmserv/control/structure_view_geometry.hpp"
#include "vmserv/geometry/collineation.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>

using namespace vmserv;

namespace {

/** Camera wMc at (x, y, h) looking along the horizontal heading \p yaw (rad from world +x), its
 *  image rows downward (camera y = world -z). */
vpHomogeneousMatrix levelPose(double x, double y, double h, double yaw) {
  // camera axes in the world: x = (sin yaw, -cos yaw, 0), y = (0, 0, -1), z = (cos yaw, sin yaw, 0)
  vpHomogeneousMatrix M;
  const double c = std::cos(yaw), s = std::sin(yaw);
  const double R[3][3] = {{s, 0.0, c}, {-c, 0.0, s}, {0.0, -1.0, 0.0}};
  for (int r = 0; r < 3; ++r) {
    for (int k = 0; k < 3; ++k)
      M[r][k] = R[r][k];
  }
  M[0][3] = x;
  M[1][3] = y;
  M[2][3] = h;
  return M;
}

/** A synthetic path through a 3D cloud with its true structure, scaled so that the first
 *  baseline is 1 (as the path's global scale). */
struct StructurePath {
  test::PlanarScene scene; // (its points are 3D here)
  std::vector<vpHomogeneousMatrix> poses;
  double scale = 1.0; // path units per metre
  ImagePathData path;

  explicit StructurePath(std::vector<vpHomogeneousMatrix> views, bool planar = false)
      : poses(std::move(views)) {
    std::mt19937 rng(5);
    std::uniform_real_distribution<double> ux(-1.0, 3.0), uy(1.2, 3.5), uz(0.0, 1.2);
    for (int k = 0; k < 4000; ++k)
      scene.points.emplace_back(ux(rng), planar ? 0.0 : uy(rng), planar ? 0.0 : uz(rng));
    if (planar) { // a floor seen from above: x, y uniform
      std::uniform_real_distribution<double> u(-1.5, 1.5);
      for (auto &p : scene.points)
        p = Eigen::Vector3d(u(rng), u(rng), 0.0);
    }
    const Eigen::Matrix4d w0 = test::toEigen(poses[0]), w1 = test::toEigen(poses[1]);
    scale = 1.0 / (w1.topRightCorner<3, 1>() - w0.topRightCorner<3, 1>()).norm();
    std::vector<PathImage> images;
    std::vector<Eigen::Matrix4d> iM0;
    for (const vpHomogeneousMatrix &wMc : poses) {
      PathImage im = imageAt(wMc);
      const Eigen::VectorXd z = test::depths(wMc, pointsOf(im));
      im.depths = z * scale;
      images.push_back(im);
      iM0.push_back(scaled(test::toEigen(wMc.inverse() * poses[0])));
    }
    iM0[0] = Eigen::Matrix4d::Identity();
    std::vector<Eigen::Matrix3d> G(poses.size() - 1, Eigen::Matrix3d::Identity()); // unused here
    path = ImagePathData(std::move(images), std::move(G), scene.cam, std::move(iM0));
  }

  Eigen::Matrix4d scaled(Eigen::Matrix4d M) const {
    M.topRightCorner<3, 1>() *= scale;
    return M;
  }
  std::vector<Eigen::Vector3d> pointsOf(const PathImage &im) const {
    std::vector<Eigen::Vector3d> out;
    for (long id : im.ids)
      out.push_back(scene.points[id]);
    return out;
  }
  /** The points in front of wMc (0.2 m at least) that project inside the image. */
  PathImage imageAt(const vpHomogeneousMatrix &wMc) const {
    const Points2 p = test::project(scene.cam, wMc, scene.points);
    const Eigen::VectorXd z = test::depths(wMc, scene.points);
    PathImage im;
    std::vector<Eigen::Vector2d> kept;
    for (Eigen::Index j = 0; j < p.rows(); ++j)
      if (z(j) > 0.2 && p(j, 0) >= 0 && p(j, 0) <= 639 && p(j, 1) >= 0 && p(j, 1) <= 479) {
        kept.emplace_back(p(j, 0), p(j, 1));
        im.ids.push_back(static_cast<long>(j));
      }
    im.pixels.resize(static_cast<Eigen::Index>(kept.size()), 2);
    for (std::size_t k = 0; k < kept.size(); ++k)
      im.pixels.row(static_cast<Eigen::Index>(k)) = kept[k].transpose();
    return im;
  }
  /** Exact tracks in wMc of the points of path image \p source it sees. */
  TrackSet tracksAt(const vpHomogeneousMatrix &wMc, int source) const {
    return test::tracksOf(imageAt(wMc), path, source);
  }
  /** True cMi in the path's scale. */
  Eigen::Matrix4d trueCMi(const vpHomogeneousMatrix &wMc, int i) const {
    return scaled(test::toEigen(wMc.inverse() * poses[i]));
  }
};

std::vector<vpHomogeneousMatrix> turningRoute() {
  std::vector<vpHomogeneousMatrix> v;
  for (int i = 0; i < 5; ++i) // 0.12 m apart, turning 8 degrees a view
    v.push_back(levelPose(0.6 + 0.12 * i, 0.0, 0.5, M_PI / 2 - i * 8.0 * M_PI / 180.0));
  return v;
}

double medianOf(std::vector<double> v) {
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return v[v.size() / 2];
}

} // namespace

TEST(StructureViewGeometry, PoseAndPredictionsMatchTheTruth) {
  const StructurePath sp(turningRoute());
  const vpHomogeneousMatrix now = levelPose(0.75, 0.05, 0.53, M_PI / 2 - 0.2);
  StructureViewGeometry geometry(sp.path, {});
  EXPECT_FALSE(geometry.known(0));
  const TrackSet tracks = sp.tracksAt(now, 1);
  ASSERT_GT(tracks.size(), 100u);
  const GeometryUpdate g = geometry.update(tracks, 1, 2);
  ASSERT_GE(g.numDirect, 1);
  EXPECT_EQ(std::count(g.outlier.begin(), g.outlier.end(), 1), 0);
  for (int i = 0; i < sp.path.numImages(); ++i) {
    ASSERT_TRUE(geometry.known(i));
    const Eigen::Matrix4d cMi = *geometry.pose(i), truth = sp.trueCMi(now, i);
    EXPECT_LT((cMi - truth).cwiseAbs().maxCoeff(), 1e-4) << "image " << i;
  }
  // the points of the last image, not tracked, are predicted where the true camera sees them
  const Points2 truePix = test::project(sp.scene.cam, now, sp.scene.points);
  const Eigen::VectorXd trueZ = test::depths(now, sp.scene.points);
  const PathImage &im4 = sp.path.image(4);
  int predicted = 0;
  for (int row = 0; row < static_cast<int>(im4.ids.size()); ++row) {
    Eigen::Vector2d p;
    const bool ok = geometry.predict(4, row, p);
    EXPECT_EQ(ok, trueZ(im4.ids[row]) > 1e-9) << "row " << row;
    if (!ok)
      continue;
    ++predicted;
    EXPECT_LT((p - truePix.row(im4.ids[row]).transpose()).norm(), 1e-3) << "row " << row;
  }
  EXPECT_GT(predicted, 100);
}

TEST(StructureViewGeometry, OutlierTracksAreFlaggedAndTooFewKeepThePreviousPose) {
  const StructurePath sp(turningRoute());
  const vpHomogeneousMatrix now = levelPose(0.7, -0.05, 0.5, M_PI / 2 - 0.1);
  StructureViewGeometry geometry(sp.path, {});
  TrackSet tracks = sp.tracksAt(now, 1);
  std::vector<char> moved(tracks.size(), 0);
  for (std::size_t k = 0; k < tracks.size(); k += 5) { // 20 % of the tracks 25 px off
    tracks.points[k].x += 25.0f;
    moved[k] = 1;
  }
  const GeometryUpdate g = geometry.update(tracks, 1, 1);
  ASSERT_GE(g.numDirect, 1);
  EXPECT_EQ(g.outlier, moved);
  EXPECT_LT((*geometry.pose(1) - sp.trueCMi(now, 1)).cwiseAbs().maxCoeff(), 1e-4);
  // 5 tracks: no pose, the previous one is kept
  TrackSet few;
  for (std::size_t k = 1; k < 6; ++k)
    few.add(tracks.ids[k], tracks.points[k], 1);
  const GeometryUpdate h = geometry.update(few, 1, 1);
  EXPECT_EQ(h.numDirect, 0);
  EXPECT_LT((*geometry.pose(1) - sp.trueCMi(now, 1)).cwiseAbs().maxCoeff(), 1e-4);
}

TEST(StructureViewGeometry, ViewAndDepthRatiosMatchThePosesAndTheTrueDepths) {
  const StructurePath sp(turningRoute());
  const vpHomogeneousMatrix now = levelPose(0.8, 0.1, 0.47, M_PI / 2 - 0.3);
  StructureViewGeometry geometry(sp.path, {});
  geometry.update(sp.tracksAt(now, 2), 2, 3);
  const int i = 3;
  std::string why;
  const std::optional<ViewToImage> v = geometry.viewTo(i, why);
  ASSERT_TRUE(v) << why;
  // d_i: the true median depth of image i's points, in metres
  std::vector<double> z;
  const Eigen::VectorXd zi = test::depths(sp.poses[i], sp.pointsOf(sp.path.image(i)));
  for (Eigen::Index k = 0; k < zi.size(); ++k)
    z.push_back(zi(k));
  const double di = medianOf(z);
  const vpHomogeneousMatrix cMi = now.inverse() * sp.poses[i];
  const vpThetaUVector tu(cMi.getRotationMatrix());
  for (int k = 0; k < 3; ++k) {
    EXPECT_NEAR(v->partialPose(k), -cMi[k][3] / di, 1e-6);
    EXPECT_NEAR(v->partialPose(3 + k), -tu[k], 1e-6);
    EXPECT_NEAR(v->planeNormal(k), cMi[k][2], 1e-6); // image i's optical axis in the current frame
  }
  // the current camera's distance to image i's fronto-parallel plane at d_i, over d_i
  Eigen::Vector3d n(cMi[0][2], cMi[1][2], cMi[2][2]), t(cMi[0][3], cMi[1][3], cMi[2][3]);
  EXPECT_NEAR(v->distanceRatio, (di + n.dot(t)) / di, 1e-6);
  ASSERT_TRUE(v->centroid);
  // the depth ratios of image i's points: their true depth in the current frame over d_i
  const PathImage &im = sp.path.image(i);
  std::vector<long> ids(im.ids.begin(), im.ids.begin() + 30);
  const Points2 pix = test::project(sp.scene.cam, now, sp.pointsOf(im)).topRows(30);
  const Eigen::VectorXd rho = geometry.depthRatios(i, ids, sp.scene.cam.toMetric(pix));
  const Eigen::VectorXd zc = test::depths(now, sp.pointsOf(im));
  for (int k = 0; k < 30; ++k)
    EXPECT_NEAR(rho(k), zc(k) / di, 1e-6) << "point " << ids[k];
  // a point known to no image: where its ray meets the fronto-parallel plane at d_i
  Points2 centre(1, 2);
  centre << 0.0, 0.0;
  const Eigen::VectorXd r0 = geometry.depthRatios(i, {-7}, centre);
  EXPECT_NEAR(r0(0), v->distanceRatio / n.z(), 1e-9);
}

TEST(StructureViewGeometry, LocalWarpMapsThePointAndItsFrontoParallelNeighbourhood) {
  const StructurePath sp(turningRoute());
  const vpHomogeneousMatrix now = levelPose(0.7, 0.0, 0.5, M_PI / 2 - 0.15);
  StructureViewGeometry geometry(sp.path, {});
  geometry.update(sp.tracksAt(now, 1), 1, 1);
  const PathImage &im = sp.path.image(2);
  const Points2 truePix = test::project(sp.scene.cam, now, sp.scene.points);
  for (int row = 0; row < 20; ++row) {
    const std::optional<Eigen::Matrix3d> W = geometry.localWarp(2, row);
    ASSERT_TRUE(W);
    const Eigen::Vector3d q = *W * Eigen::Vector3d(im.pixels(row, 0), im.pixels(row, 1), 1.0);
    EXPECT_LT((q.hnormalized() - truePix.row(im.ids[row]).transpose()).norm(), 1e-3);
    // a neighbour at the same depth in image 2's frame, 5 px to the right
    const Eigen::Vector3d ray =
        sp.scene.cam.Kinv() * Eigen::Vector3d(im.pixels(row, 0) + 5.0, im.pixels(row, 1), 1.0);
    const double Z = im.depths(row) / sp.scale;
    const Eigen::Matrix4d wM2 = test::toEigen(sp.poses[2]);
    const Eigen::Vector3d Xw = wM2.topLeftCorner<3, 3>() * (Z * ray) + wM2.topRightCorner<3, 1>();
    const Points2 nb = test::project(sp.scene.cam, now, {Xw});
    const Eigen::Vector3d qn = *W * Eigen::Vector3d(im.pixels(row, 0) + 5.0, im.pixels(row, 1), 1.0);
    EXPECT_LT((qn.hnormalized() - nb.row(0).transpose()).norm(), 1e-3);
  }
}

TEST(StructureViewGeometry, AgreesWithThePlanarGeometryOnAFrontoParallelPlanarPath) {
  // views looking straight down at the floor: every depth is the height, d_i = h
  std::vector<vpHomogeneousMatrix> views;
  for (int i = 0; i < 4; ++i)
    views.push_back(test::downPose(0.25 * i, 0.0, 0.8));
  const StructurePath sp(views, true);
  std::vector<PathImage> images;
  std::vector<Eigen::Matrix3d> G;
  for (int i = 0; i < sp.path.numImages(); ++i) {
    images.push_back(sp.path.image(i));
    images.back().depths.resize(0);
  }
  for (int i = 0; i + 1 < sp.path.numImages(); ++i)
    G.push_back(test::trueCollineation(sp.scene.cam, sp.poses[i], sp.poses[i + 1]));
  const ImagePathData planar(images, G, sp.scene.cam);
  const vpHomogeneousMatrix now = test::downPose(0.3, 0.05, 0.75, 0.1, 0.03, -0.02);
  HomographyViewGeometry hg(planar, {});
  StructureViewGeometry sg(sp.path, {});
  const TrackSet tracks = sp.tracksAt(now, 1);
  hg.update(tracks, 1, 2);
  sg.update(tracks, 1, 2);
  for (int i = 1; i <= 2; ++i) {
    std::string why;
    const std::optional<ViewToImage> a = hg.viewTo(i, why), b = sg.viewTo(i, why);
    ASSERT_TRUE(a && b) << why;
    EXPECT_LT((a->partialPose - b->partialPose).norm(), 1e-3) << "image " << i;
    EXPECT_LT((a->planeNormal - b->planeNormal).norm(), 1e-3);
    EXPECT_NEAR(a->distanceRatio, b->distanceRatio, 1e-3);
    EXPECT_LT(test::transferGap(*hg.collineation(i), *sg.collineation(i)), 0.05);
  }
}

TEST(ImagePathStructure, BadStructuresAreRefusedNamingTheFault) {
  const StructurePath sp(turningRoute());
  auto build = [&](auto &&edit) {
    std::vector<PathImage> images;
    std::vector<Eigen::Matrix4d> poses;
    for (int i = 0; i < sp.path.numImages(); ++i) {
      images.push_back(sp.path.image(i));
      poses.push_back(sp.path.pose(i));
    }
    edit(images, poses);
    std::vector<Eigen::Matrix3d> G(images.size() - 1, Eigen::Matrix3d::Identity());
    try {
      ImagePathData p(images, G, sp.scene.cam, poses);
    } catch (const InvalidInput &e) {
      return std::string(e.what());
    }
    return std::string("accepted");
  };
  using Images = std::vector<PathImage>;
  using Poses = std::vector<Eigen::Matrix4d>;
  EXPECT_EQ(build([](Images &, Poses &) {}), "accepted");
  EXPECT_NE(build([](Images &, Poses &p) { p.pop_back(); }).find("5 images need 5 poses iM0, got 4"),
            std::string::npos);
  EXPECT_NE(build([](Images &, Poses &p) { p[2](0, 0) = 2.0; }).find("poses[2]"), std::string::npos);
  EXPECT_NE(build([](Images &, Poses &p) { p[0](0, 3) = 0.1; }).find("poses[0] (0M0) must be the identity"),
            std::string::npos);
  EXPECT_NE(
      build([](Images &im, Poses &) { im[1].depths.conservativeResize(3); }).find("depths[1]: expected"),
      std::string::npos);
  EXPECT_NE(build([](Images &im, Poses &) { im[3].depths(7) = -1.0; }).find("depths[3]: depth 7 is -1"),
            std::string::npos);
  EXPECT_NE(build([](Images &im, Poses &) {
              im[3].depths(2) = std::numeric_limits<double>::infinity();
            }).find("depths[3]: depth 2 is inf"),
            std::string::npos);
  EXPECT_NE(build([](Images &im, Poses &) {
              im[2].depths.setConstant(std::numeric_limits<double>::quiet_NaN());
            }).find("depths[2]: only 0 points have a depth"),
            std::string::npos);
  // NaN depths are points without depth: accepted, and not predicted from that image
  EXPECT_EQ(build([](Images &im, Poses &) { im[2].depths(0) = std::numeric_limits<double>::quiet_NaN(); }),
            "accepted");
  // depths without poses
  std::vector<PathImage> images{sp.path.image(0), sp.path.image(1)};
  EXPECT_THROW(ImagePathData(images, {Eigen::Matrix3d::Identity()}, sp.scene.cam), InvalidInput);
  EXPECT_THROW(StructureViewGeometry(ImagePathData(), {}), InvalidInput);
}
