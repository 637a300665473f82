// The planar scene renderer and the simulated camera against independent geometry: projections
// computed from K and wMc, ViSP's exponential map.
#include "synthetic.hpp"

#include "vmserv/sim/scene_renderer.hpp"
#include "vmserv/sim/simulated_camera.hpp"

#include <gtest/gtest.h>
#include <visp3/core/vpExponentialMap.h>

#include <cmath>

using namespace vmserv;
using vmserv::test::downPose;
using vmserv::test::toEigen;

namespace {

constexpr unsigned char kBackground = 30;
constexpr unsigned char kPaper = 220;
constexpr unsigned char kMark = 90;

/** Outer corners of a w x h texture centred at (cx, cy), turned by yaw counter-clockwise. */
TextureCorners cornersOf(double cx, double cy, double w, double h, double yaw = 0.0) {
  const double c = std::cos(yaw), s = std::sin(yaw);
  const double local[4][2] = {{-w / 2, h / 2}, {w / 2, h / 2}, {w / 2, -h / 2}, {-w / 2, -h / 2}};
  TextureCorners out;
  for (int k = 0; k < 4; ++k)
    out.row(k) << cx + c * local[k][0] - s * local[k][1], cy + s * local[k][0] + c * local[k][1], 0.0;
  return out;
}

/** A uniform texture with a darker square block in its first rows and columns (its top-left). */
vpImage<unsigned char> markedTexture(unsigned int h, unsigned int w, unsigned int mark) {
  vpImage<unsigned char> img(h, w, kPaper);
  for (unsigned int i = 0; i < mark; ++i)
    for (unsigned int j = 0; j < mark; ++j)
      img[i][j] = kMark;
  return img;
}

Eigen::Vector2d projectPoint(const CameraIntrinsics &cam, const vpHomogeneousMatrix &wMc,
                             const Eigen::Vector3d &pw) {
  return test::project(cam, wMc, {pw}).row(0).transpose();
}

/** Sub-pixel column where row \p v of \p img crosses \p level between columns [j0, j1]. */
double crossingInRow(const vpImage<unsigned char> &img, int v, int j0, int j1, double level) {
  for (int j = j0; j < j1; ++j) {
    const double a = img[v][j], b = img[v][j + 1];
    if ((a - level) * (b - level) <= 0.0 && a != b)
      return j + (level - a) / (b - a);
  }
  return std::nan("");
}

/** Centroid (u, v) of the pixels of \p img equal to \p level within +-10. */
Eigen::Vector2d centroidOfLevel(const vpImage<unsigned char> &img, unsigned char level, int &count) {
  Eigen::Vector2d sum(0, 0);
  count = 0;
  for (unsigned int i = 0; i < img.getHeight(); ++i)
    for (unsigned int j = 0; j < img.getWidth(); ++j)
      if (std::abs(static_cast<int>(img[i][j]) - level) <= 10) {
        sum += Eigen::Vector2d(j, i);
        ++count;
      }
  return count ? Eigen::Vector2d(sum / count) : sum;
}

} // namespace

TEST(SceneRenderer, StraightDownPoseFromTheConventions) {
  // "x y h pi 0 0": camera x = world x, camera y = world -y, looking down.
  const vpHomogeneousMatrix wMc(0.1, 0.2, 0.8, M_PI, 0, 0);
  const Eigen::Matrix4d M = toEigen(wMc);
  EXPECT_NEAR(M(0, 0), 1.0, 1e-12);
  EXPECT_NEAR(M(1, 1), -1.0, 1e-12);
  EXPECT_NEAR(M(2, 2), -1.0, 1e-12);
}

TEST(SceneRenderer, TopLeftOfTheFileAppearsTopLeftFromAbove) {
  CameraIntrinsics cam;
  SceneRenderer r;
  r.setBackground(kBackground);
  // 0.40 m x 0.30 m, 400 x 300 texels; a 60-texel mark at the file's top-left.
  r.addTexture(markedTexture(300, 400, 60), cornersOf(0.0, 0.0, 0.40, 0.30));
  const vpHomogeneousMatrix wMc(0.0, 0.0, 0.8, M_PI, 0, 0);
  const vpImage<unsigned char> img = r.render(toEigen(wMc), cam);
  ASSERT_EQ(img.getWidth(), 640u);
  ASSERT_EQ(img.getHeight(), 480u);
  int n = 0;
  const Eigen::Vector2d c = centroidOfLevel(img, kMark, n);
  ASSERT_GT(n, 1000);
  // The mark's centre on the plane: 30 mm in from the left (x = -0.17) and from the top (y = +0.12).
  const Eigen::Vector2d expected = projectPoint(cam, wMc, {-0.17, 0.12, 0.0});
  EXPECT_LT((c - expected).norm(), 1.0)
      << "mark at " << c.transpose() << ", expected " << expected.transpose();
  // Seen from above, top-left stays top-left: small u and small v.
  EXPECT_LT(c.x(), 320.0);
  EXPECT_LT(c.y(), 240.0);
}

TEST(SceneRenderer, YawTurnsCounterClockwiseSeenFromAbove) {
  CameraIntrinsics cam;
  SceneRenderer r;
  r.setBackground(kBackground);
  r.addTexture(markedTexture(300, 400, 60), cornersOf(0.0, 0.0, 0.40, 0.30, M_PI / 2));
  const vpHomogeneousMatrix wMc(0.0, 0.0, 0.8, M_PI, 0, 0);
  const vpImage<unsigned char> img = r.render(toEigen(wMc), cam);
  int n = 0;
  const Eigen::Vector2d c = centroidOfLevel(img, kMark, n);
  ASSERT_GT(n, 1000);
  // A quarter turn counter-clockwise takes the top-left corner to the bottom-left:
  // world (-0.12, -0.17), i.e. left of and below the centre in the image.
  const Eigen::Vector2d expected = projectPoint(cam, wMc, {-0.12, -0.17, 0.0});
  EXPECT_LT((c - expected).norm(), 1.0)
      << "mark at " << c.transpose() << ", expected " << expected.transpose();
  EXPECT_LT(c.x(), 320.0);
  EXPECT_GT(c.y(), 240.0);
}

TEST(SceneRenderer, EdgesLieOnTheProjectedEdgesForTiltedViews) {
  CameraIntrinsics cam;
  SceneRenderer r;
  r.setBackground(kBackground);
  const TextureCorners corners = cornersOf(0.02, -0.01, 0.36, 0.27, 0.4);
  r.addTexture(vpImage<unsigned char>(270, 360, kPaper), corners);
  const double level = 0.5 * (kBackground + kPaper);
  const vpHomogeneousMatrix poses[] = {downPose(0.0, 0.0, 0.8), downPose(0.03, -0.02, 0.7, 0.3, 0.12, -0.08),
                                       downPose(-0.05, 0.04, 0.9, -1.1, -0.15, 0.1)};
  for (const auto &wMc : poses) {
    const vpImage<unsigned char> img = r.render(toEigen(wMc), cam);
    Eigen::Vector2d p[4];
    for (int k = 0; k < 4; ++k)
      p[k] = projectPoint(cam, wMc, corners.row(k).transpose());
    // Along rows crossing the quad, the first and last crossings of the mid level must lie where
    // the projected edges cross that row.
    double vmin = 1e9, vmax = -1e9;
    for (const auto &q : p)
      vmin = std::min(vmin, q.y()), vmax = std::max(vmax, q.y());
    int checked = 0;
    const int vFirst = std::max(2, static_cast<int>(vmin) + 3),
              vLast = std::min(477, static_cast<int>(vmax) - 3);
    for (int v = vFirst; v < vLast; v += 7) {
      double left = 1e9, right = -1e9;
      for (int k = 0; k < 4; ++k) {
        const Eigen::Vector2d a = p[k], b = p[(k + 1) % 4];
        if ((a.y() - v) * (b.y() - v) < 0.0) {
          const double u = a.x() + (v - a.y()) / (b.y() - a.y()) * (b.x() - a.x());
          left = std::min(left, u), right = std::max(right, u);
        }
      }
      if (left < 2.0 || right > 637.0)
        continue; // the quad leaves the image on this row
      const double uL = crossingInRow(img, v, 0, 639, level);
      double uR = std::nan("");
      for (int j = 638; j >= 0 && std::isnan(uR); --j) {
        const double a = img[v][j], b = img[v][j + 1];
        if ((a - level) * (b - level) <= 0.0 && a != b)
          uR = j + (level - a) / (b - a);
      }
      ASSERT_FALSE(std::isnan(uL));
      ASSERT_FALSE(std::isnan(uR));
      EXPECT_NEAR(uL, left, 0.5) << "row " << v;
      EXPECT_NEAR(uR, right, 0.5) << "row " << v;
      ++checked;
    }
    EXPECT_GT(checked, 20);
  }
}

TEST(SceneRenderer, CoversTheLastRowAndColumn) {
  // A texture much larger than the view: no background pixel anywhere, borders included.
  CameraIntrinsics cam;
  SceneRenderer r;
  r.setBackground(kBackground);
  r.addTexture(vpImage<unsigned char>(200, 200, kPaper), cornersOf(0.0, 0.0, 4.0, 4.0));
  const vpImage<unsigned char> img = r.render(toEigen(downPose(0.1, 0.1, 0.8, 0.2, 0.1, 0.0)), cam);
  for (unsigned int i = 0; i < img.getHeight(); ++i)
    for (unsigned int j = 0; j < img.getWidth(); ++j)
      ASSERT_EQ(img[i][j], kPaper) << "pixel (" << j << ", " << i << ")";
}

TEST(SceneRenderer, LaterTexturesCoverEarlierOnes) {
  CameraIntrinsics cam;
  SceneRenderer r;
  r.setBackground(kBackground);
  r.addTexture(vpImage<unsigned char>(100, 100, 200), cornersOf(0.0, 0.0, 0.3, 0.3));
  r.addTexture(vpImage<unsigned char>(100, 100, 60), cornersOf(0.1, 0.0, 0.3, 0.3));
  const vpImage<unsigned char> img = r.render(toEigen(downPose(0.0, 0.0, 0.8)), cam);
  // u = 600 x / 0.8 + 320: x = -0.1 -> 245 (first only), x = 0.1 -> 395 (both: second wins),
  // x = 0.22 -> 485 (second only); x = -0.3 -> 95 (none).
  EXPECT_EQ(img[240][245], 200);
  EXPECT_EQ(img[240][395], 60);
  EXPECT_EQ(img[240][485], 60);
  EXPECT_EQ(img[240][95], kBackground);
}

TEST(SceneRenderer, NothingIsSeenFromBelowOrLookingAway) {
  CameraIntrinsics cam;
  SceneRenderer r;
  r.setBackground(kBackground);
  r.addTexture(vpImage<unsigned char>(100, 100, kPaper), cornersOf(0.0, 0.0, 1.0, 1.0));
  // Below the plane, looking up at the back of the texture.
  const vpImage<unsigned char> below = r.render(toEigen(vpHomogeneousMatrix(0, 0, -0.8, 0, 0, 0)), cam);
  // Above the plane, looking up (identity rotation: optical axis along world +z).
  const vpImage<unsigned char> away = r.render(toEigen(vpHomogeneousMatrix(0, 0, 0.8, 0, 0, 0)), cam);
  for (unsigned int i = 0; i < 480; i += 7)
    for (unsigned int j = 0; j < 640; j += 7) {
      ASSERT_EQ(below[i][j], kBackground);
      ASSERT_EQ(away[i][j], kBackground);
    }
}

TEST(SceneRenderer, RejectsBadTexturesAndPoses) {
  SceneRenderer r;
  const vpImage<unsigned char> img(10, 10, kPaper);
  TextureCorners mirrored = cornersOf(0, 0, 0.2, 0.1);
  mirrored.row(0).swap(mirrored.row(3));
  mirrored.row(1).swap(mirrored.row(2));
  EXPECT_THROW(r.addTexture(img, mirrored), InvalidInput);
  TextureCorners lifted = cornersOf(0, 0, 0.2, 0.1);
  lifted(2, 2) = 0.01;
  EXPECT_THROW(r.addTexture(img, lifted), InvalidInput);
  TextureCorners skewed = cornersOf(0, 0, 0.2, 0.1);
  skewed(1, 1) += 0.02;
  skewed(2, 1) += 0.02;
  EXPECT_THROW(r.addTexture(img, skewed), InvalidInput);
  EXPECT_THROW(r.addTexture(vpImage<unsigned char>(1, 10), cornersOf(0, 0, 0.2, 0.1)), InvalidInput);
  EXPECT_EQ(r.textureCount(), 0u);

  r.addTexture(img, cornersOf(0, 0, 0.2, 0.1));
  Pose scaled = toEigen(downPose(0, 0, 0.8));
  scaled.topLeftCorner<3, 3>() *= 1.01;
  EXPECT_THROW(r.render(scaled, CameraIntrinsics{}), InvalidInput);
  Pose badRow = toEigen(downPose(0, 0, 0.8));
  badRow(3, 0) = 0.1;
  EXPECT_THROW(r.render(badRow, CameraIntrinsics{}), InvalidInput);
  Pose reflection = Pose::Identity();
  reflection(0, 0) = -1.0;
  EXPECT_THROW(r.render(reflection, CameraIntrinsics{}), InvalidInput);
}

TEST(SimulatedCamera, TwistFollowsTheExponentialMap) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> U(-1.0, 1.0);
  for (int trial = 0; trial < 20; ++trial) {
    const vpHomogeneousMatrix wMc0 =
        downPose(U(rng), U(rng), 0.8 + 0.2 * U(rng), 3 * U(rng), 0.3 * U(rng), 0.3 * U(rng));
    SimulatedCamera camera(toEigen(wMc0));
    // Well above vpSimulatorCamera's default limits (0.2 m/s, 0.7 rad/s): not scaled down.
    Vector6 v;
    v << 2 * U(rng), 2 * U(rng), 2 * U(rng), 3 * U(rng), 3 * U(rng), 3 * U(rng);
    const double dt = 0.05 + 0.2 * (U(rng) + 1.0);
    camera.applyTwist(v, dt);
    vpColVector vv(6);
    for (unsigned int k = 0; k < 6; ++k)
      vv[k] = v(k);
    const Eigen::Matrix4d expected = toEigen(wMc0 * vpExponentialMap::direct(vv, dt));
    EXPECT_LT((camera.pose() - expected).cwiseAbs().maxCoeff(), 1e-12);
  }
}

TEST(SimulatedCamera, PureMotionsMoveAsExpected) {
  // Looking down from (0, 0, 0.8): +vz for 1 s moves 0.1 m toward the plane; wz turns about the
  // optical axis without moving the centre.
  SimulatedCamera camera(toEigen(vpHomogeneousMatrix(0, 0, 0.8, M_PI, 0, 0)));
  Vector6 v = Vector6::Zero();
  v(2) = 0.1;
  camera.applyTwist(v, 1.0);
  EXPECT_NEAR(camera.pose()(2, 3), 0.7, 1e-12);
  v.setZero();
  v(5) = 0.5;
  camera.applyTwist(v, 2.0);
  const Pose M = camera.pose();
  const Eigen::Vector3d t = M.topRightCorner<3, 1>();
  EXPECT_NEAR(t.norm(), 0.7, 1e-12);
  EXPECT_NEAR(std::acos(std::clamp(M(0, 0), -1.0, 1.0)), 1.0, 1e-9);
}

TEST(SimulatedCamera, ZeroStepAndInvalidInput) {
  const Pose start = toEigen(downPose(0.1, 0.2, 0.8, 0.5));
  SimulatedCamera camera(start);
  Vector6 v;
  v << 0.1, 0.2, 0.3, 0.1, 0.2, 0.3;
  camera.applyTwist(v, 0.0);
  EXPECT_LT((camera.pose() - start).cwiseAbs().maxCoeff(), 1e-15);
  EXPECT_THROW(camera.applyTwist(v, -0.1), InvalidInput);
  EXPECT_THROW(camera.applyTwist(v, std::nan("")), InvalidInput);
  Vector6 fast = v;
  fast(4) = 2 * SimulatedCamera::kMaxRotationVelocity;
  EXPECT_THROW(camera.applyTwist(fast, 0.1), InvalidInput);
  Vector6 nan = v;
  nan(0) = std::nan("");
  EXPECT_THROW(camera.applyTwist(nan, 0.1), InvalidInput);
  EXPECT_LT((camera.pose() - start).cwiseAbs().maxCoeff(), 1e-15);
  Pose bad = start;
  bad(0, 1) += 0.01;
  EXPECT_THROW(camera.setPose(bad), InvalidInput);
  EXPECT_THROW(SimulatedCamera{bad}, InvalidInput);
  const Pose there = toEigen(downPose(-0.3, 0.4, 0.6, -1.0));
  camera.setPose(there);
  EXPECT_LT((camera.pose() - there).cwiseAbs().maxCoeff(), 1e-15);
}
